"""What the theory says about a scenario's gains: ``check(scenario) -> DesignReport``.

Observer matrices and ``P_s`` (docs/method.md §2, (6)), ``omega_{i,1}`` (12), ``omega_{i,2}``
(14), every Theorem 1 / Remark 5 condition of docs/method.md §4, the A2 estimate of each
``k_{i,m}`` and the A3 extremes of ``phi_i``; ``suggest_gains`` builds gains that meet the
evaluable conditions."""

from .a2 import A2Estimate as A2Estimate
from .a2 import estimate_k as estimate_k
from .a3 import A3Bounds as A3Bounds
from .a3 import A3Error as A3Error
from .a3 import sensitivity_bounds as sensitivity_bounds
from .observer import A_s as A_s
from .observer import B_s as B_s
from .observer import P_s as P_s
from .observer import observer_poles as observer_poles
from .report import DesignReport as DesignReport
from .report import SubsystemReport as SubsystemReport
from .report import check as check
from .suggest import Suggestion as Suggestion
from .suggest import suggest_gains as suggest_gains
from .table import format_report as format_report
from .theorem import Condition as Condition
from .theorem import D_min_theorem as D_min_theorem
from .theorem import omega1 as omega1
from .theorem import omega2 as omega2
from .toml_writer import scenario_to_toml as scenario_to_toml
from .toml_writer import write_scenario as write_scenario

__all__ = [
    "A2Estimate",
    "A3Bounds",
    "A3Error",
    "A_s",
    "B_s",
    "Condition",
    "D_min_theorem",
    "DesignReport",
    "P_s",
    "SubsystemReport",
    "Suggestion",
    "check",
    "estimate_k",
    "format_report",
    "observer_poles",
    "omega1",
    "omega2",
    "scenario_to_toml",
    "sensitivity_bounds",
    "suggest_gains",
    "write_scenario",
]
