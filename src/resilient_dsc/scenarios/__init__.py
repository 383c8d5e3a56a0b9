"""User input as data: the schema and the shipped examples (the safe expression compiler
they use is :mod:`resilient_dsc.expr`, at the package's base, re-exported here)."""

from __future__ import annotations

from ..expr import ExpressionError, parse
from .registry import SHIPPED, list_scenarios, load_scenario, shipped_path
from .ring import pendulum_ring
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
    "pendulum_ring",
    "scenario_from_dict",
    "shipped_path",
]
