"""A plant file with or without controller tables -> a :class:`Scenario` to design for.

``design`` starts from the plant (1): ``x0``, ``psi`` and ``sensitivity`` of every subsystem.
A subsystem without ``[subsystems.controller]`` gets a *provisional* proposed controller
(observer polynomial ``(s + 1)^n``, every other gain 1, ``k = 0``) so the file loads
through the one scenario reader (:func:`resilient_dsc.scenarios.schema.scenario_from_dict`,
with its messages); :mod:`.start` replaces those gains before anything runs. A subsystem
that has a table keeps its gains as the user's starting point.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from ..control.gains import ProposedGains, binomial_row
from ..errors import InputError
from ..scenarios import Scenario
from ..scenarios.registry import SHIPPED
from ..scenarios.schema import read_toml_file, scenario_from_dict


@dataclass(frozen=True)
class PlantInput:
    """The plant as read: the scenario (provisional gains where none were given), which
    subsystems came with gains of their own, and the file it came from."""

    scenario: Scenario
    given: tuple[bool, ...]  #: subsystem i (1-based: index i-1) had a controller table
    path: Path | None


def _provisional(n: int) -> dict:
    return {
        "type": "proposed",
        "D": 1.0,
        "b": list(binomial_row(n, 0)),
        "alpha": [1.0] * n,
        "kappa": [0.1] * (n - 1),
        "delta": 1.0,
        "rho": 1.0,
        "sigma": 1e-4,
        "k": [0.0] * n,
    }


def load_plant(source: str | Path) -> PlantInput:
    """Read a plant file (``.toml``; controller tables optional) or a shipped scenario name.

    Raises
    ------
    InputError
        One line ``FILE: FIELD: what is wrong``, as for any scenario file.
    """
    text = str(source)
    if text in SHIPPED and not Path(text).exists():
        from ..scenarios import load_scenario

        sc = load_scenario(text)
        return PlantInput(sc, (True,) * sc.N, None)
    path = Path(source)
    data = read_toml_file(path)
    subs = data.get("subsystems") if isinstance(data, dict) else None
    given: list[bool] = []
    if isinstance(subs, list):
        data = copy.deepcopy(data)
        for s in data["subsystems"]:
            if not isinstance(s, dict):
                continue
            has = "controller" in s
            given.append(has)
            x0 = s.get("x0")
            if not has and isinstance(x0, list) and len(x0) >= 2:
                s["controller"] = _provisional(len(x0))
    sc = scenario_from_dict(data, source=str(path), default_name=path.stem)
    if not all(isinstance(s.controller, ProposedGains) for s in sc.subsystems):
        bad = next(
            i for i, s in enumerate(sc.subsystems, 1) if not isinstance(s.controller, ProposedGains)
        )
        raise InputError(
            f"{path}: subsystems[{bad}].controller: design tunes the proposed controller; "
            "drop this table (design derives the gains) or make it type = 'proposed'"
        )
    return PlantInput(sc, tuple(given), path)
