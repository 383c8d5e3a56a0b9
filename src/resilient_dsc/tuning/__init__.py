"""Robust gain tuning: ``tune(spec, out=...)`` searches gains over a fixed training set of the
uncertainty set with Optuna, validates them on a held-out set and writes ``tuned.toml``.

Modules: :mod:`.spec` (TOML -> TuneSpec), :mod:`.space` (free gains <-> parameters),
:mod:`.training` (training / validation draws), :mod:`.objective` (risk and constraints),
:mod:`.evaluate` (compiled batch, Dask), :mod:`.study` (storage, ask/tell, resume),
:mod:`.validate`, :mod:`.report`, :mod:`.figures`, :mod:`.api`.
"""

from .api import TuneResult, read_report, tune
from .spec import TuneSpec, load_tune_spec, tune_spec_from_dict

__all__ = ["TuneResult", "TuneSpec", "load_tune_spec", "read_report", "tune", "tune_spec_from_dict"]
