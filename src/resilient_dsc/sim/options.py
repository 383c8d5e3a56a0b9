"""``SolverOptions``: the integrator settings of one run, as one frozen value.

Both backends, the real loop and every many-run job read their settings from this value (the
public functions keep their keywords and build it once, :func:`solver_options`): the method
(any name of the registry, :mod:`resilient_dsc.integrators`), the tolerances, the largest
step, the divergence bound and the budget of right-hand-side calls.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from ..integrators import REGISTRY

#: the settings a call, a scenario's ``[solver]`` table or a spec may give
SOLVER_KEYS = ("method", "rtol", "atol", "max_step", "divergence_bound", "max_nfev")


@dataclass(frozen=True)
class SolverOptions:
    """Integrator settings (SciPy's semantics for ``method``, ``rtol``, ``atol``,
    ``max_step``).

    The defaults are the reference path's: tight enough that halving ``rtol`` and ``atol``
    moves Example 2's outputs by less than 1e-7 (tested in ``tests/sim/test_reference.py``).
    """

    method: str = "DOP853"  #: a name of the method registry
    rtol: float = 1e-11
    atol: float = 1e-13
    max_step: float = np.inf
    divergence_bound: float = 1e6  #: a state of magnitude beyond this ends the run as "diverged"
    max_nfev: int | None = None  #: budget of right-hand-side calls (None: unlimited)

    def __post_init__(self) -> None:
        if self.method not in REGISTRY:
            raise ValueError(f"method must be one of {', '.join(REGISTRY)}, got {self.method!r}")
        if not (self.rtol > 0 and self.atol > 0):
            raise ValueError(f"rtol and atol must be > 0, got {self.rtol}, {self.atol}")
        if not self.max_step > 0:
            raise ValueError(f"max_step must be > 0, got {self.max_step}")
        if not self.divergence_bound > 0:
            raise ValueError(f"divergence_bound must be > 0, got {self.divergence_bound}")


assert tuple(f.name for f in fields(SolverOptions)) == SOLVER_KEYS


def solver_options(defaults: Mapping = (), **given) -> SolverOptions:
    """The options of a call: the ``given`` settings that are not None, else ``defaults``
    (a scenario's ``[solver]`` table, as pairs or a mapping), else :class:`SolverOptions`'s."""
    settings = dict(defaults)
    settings.update({k: v for k, v in given.items() if v is not None})
    return SolverOptions(**settings)


__all__ = ["SOLVER_KEYS", "SolverOptions", "solver_options"]
