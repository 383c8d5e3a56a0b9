"""User input as data: schema, safe expression compiler, shipped examples."""

from .expr import ExpressionError, parse
from .registry import SHIPPED, list_scenarios, load_scenario, shipped_path
from .schema import Scenario, ScenarioError, SubsystemSpec, load_toml, scenario_from_dict

__all__ = [
    "SHIPPED",
    "ExpressionError",
    "Scenario",
    "ScenarioError",
    "SubsystemSpec",
    "list_scenarios",
    "load_scenario",
    "load_toml",
    "parse",
    "scenario_from_dict",
    "shipped_path",
]
