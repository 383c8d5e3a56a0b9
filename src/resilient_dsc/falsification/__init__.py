"""Falsification: ``falsify(spec, out=...)`` searches the uncertainty box for the profile that
maximises a continuous violation measure of a requirement (Optuna CMA-ES with restarts, or
TPE), and writes the worst profile as a scenario file that ``resilient-dsc run`` reproduces.

Modules: :mod:`.spec` (TOML -> FalsifySpec), :mod:`.measure` (the violation measure),
:mod:`.search` (box, samplers, restarts, resume), :mod:`.api`, :mod:`.report`,
:mod:`.figures`.
"""

from .api import EXIT_VIOLATION, FalsifyResult, falsify
from .spec import FalsifySpec, falsify_spec_from_dict, load_falsify_spec

__all__ = [
    "EXIT_VIOLATION",
    "FalsifyResult",
    "FalsifySpec",
    "falsify",
    "falsify_spec_from_dict",
    "load_falsify_spec",
]
