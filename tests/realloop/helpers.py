"""Reference problems for the real-loop tests."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources

from resilient_dsc.scenarios.schema import scenario_from_dict


def example_table(name: str = "example2") -> dict:
    """The shipped scenario as a TOML table (to be modified by a test)."""
    text = resources.files("resilient_dsc.scenarios").joinpath(f"data/{name}.toml").read_text()
    return tomllib.loads(text)


def scenario_with(name: str = "example2", **top) -> object:
    """Shipped scenario with top-level keys added; ``subsystems`` entries may be dicts to merge
    into subsystem i (given as ``sub1={...}``)."""
    data = copy.deepcopy(example_table(name))
    for key, value in top.items():
        if key.startswith("sub") and key[3:].isdigit():
            data["subsystems"][int(key[3:]) - 1].update(value)
        else:
            data[key] = value
    return scenario_from_dict(data, source=f"{name}+test")


def linear_chain(L: float = 2.0) -> dict:
    """One double integrator (psi = 0, phi = 1) under the domination controller with gain L."""
    return {
        "name": "chain",
        "horizon": 1.0,
        "output_step": 0.01,
        "subsystems": [
            {
                "x0": [0.5, -0.2],
                "sensitivity": "1",
                "psi": ["0", "0"],
                "controller": {"type": "domination", "L": L},
            }
        ],
        "solver": {"rtol": 1e-12, "atol": 1e-14},
    }
