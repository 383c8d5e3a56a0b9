"""User input as data: schema, safe expression compiler, shipped examples.

Names are resolved lazily (PEP 562) so that ``resilient_dsc.expr`` can be imported
by ``model/`` without importing the schema, which itself builds on ``model/``.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "ExpressionError": "expr",
    "parse": "expr",
    "pendulum_ring": "ring",
    "SHIPPED": "registry",
    "list_scenarios": "registry",
    "load_scenario": "registry",
    "shipped_path": "registry",
    "Scenario": "schema",
    "ScenarioError": "schema",
    "SubsystemSpec": "schema",
    "load_toml": "schema",
    "scenario_from_dict": "schema",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
