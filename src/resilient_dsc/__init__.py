"""resilient-dsc: decentralized adaptive DSC with corrupted outputs (Jeong & Yoo 2020).

Public API::

    from resilient_dsc import load_scenario, simulate
    result = simulate(load_scenario("example2"), controller="proposed")
    result.summary(); result.to_csv("out/trajectory.csv")
"""

from . import realloop as realloop  # registers the real loop's scenario tables (schema)
from ._version import __version__
from .control import DominationGains, ProposedGains
from .falsification import FalsifyResult, falsify
from .fmi import export_fmu
from .front import simulate
from .integrators import REGISTRY as METHODS
from .integrators import Method
from .requirements import Requirement, parse_requirement, robustness_batch
from .robust_tune import tune
from .scenarios import Scenario, ScenarioError, list_scenarios, load_scenario
from .scenarios.ring import pendulum_ring
from .sim import SimulationFailed, SimulationResult, SolverOptions, choose_domination_L
from .sim.batch import batch_method, simulate_batch
from .sweeps import sweep
from .theory import DesignReport, check
from .tuning import TuneResult
from .warm import warm_engine
from .workflow import DesignResult, design

__all__ = [
    "DesignReport",
    "DesignResult",
    "DominationGains",
    "METHODS",
    "Method",
    "FalsifyResult",
    "ProposedGains",
    "Requirement",
    "Scenario",
    "ScenarioError",
    "SimulationFailed",
    "SimulationResult",
    "SolverOptions",
    "TuneResult",
    "__version__",
    "batch_method",
    "check",
    "design",
    "choose_domination_L",
    "export_fmu",
    "falsify",
    "list_scenarios",
    "load_scenario",
    "parse_requirement",
    "pendulum_ring",
    "robustness_batch",
    "simulate",
    "simulate_batch",
    "sweep",
    "tune",
    "warm_engine",
]
