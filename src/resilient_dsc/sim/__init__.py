"""How it is integrated: closed-loop assembly and the SciPy reference path."""

from ._fast.cache import cache_dir as engine_cache_dir
from ._fast.system import COMPILED_METHODS
from .closed_loop import ClosedLoop
from .gain_rule import L_GRID, GainRuleError
from .options import SolverOptions
from .reference import METHODS, ReferenceOptions
from .result import SimulationFailed, SimulationResult
from .simulate import choose_domination_L, output_grid, resolve_gains, simulate_loop

__all__ = [
    "COMPILED_METHODS",
    "L_GRID",
    "METHODS",
    "ClosedLoop",
    "GainRuleError",
    "ReferenceOptions",
    "SimulationFailed",
    "SimulationResult",
    "SolverOptions",
    "choose_domination_L",
    "engine_cache_dir",
    "output_grid",
    "resolve_gains",
    "simulate_loop",
]
