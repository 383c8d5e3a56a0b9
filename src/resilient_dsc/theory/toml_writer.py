"""Write a :class:`~resilient_dsc.scenarios.Scenario` back to the scenario TOML format.

The standard library reads TOML (:mod:`tomllib`) but does not write it; :mod:`tomlkit` does
(quoting, escapes, comments, arrays of tables). This module only decides *what* is written,
in the layout of the shipped scenario files: top-level scalars, ``[constants]``, one
``[[subsystems]]`` table per subsystem with its ``[subsystems.controller]``, and
``[solver]``. Floats keep their shortest round-trip ``repr``. Expressions are written as
the user's text when it is known, otherwise reconstructed from the tree (:func:`unparse`).
"""

from __future__ import annotations

import math
from pathlib import Path

import tomlkit

from .._atomic import write_text
from ..control.gains import DominationGains, ProposedGains
from ..errors import InputError
from ..expr import Binary, Call, Expr, Num, Unary, Var
from ..scenarios import Scenario


def unparse(e: Expr) -> str:
    """Expression text for a tree (fully parenthesised; parses back to an equal tree)."""
    if isinstance(e, Num):
        if not math.isfinite(e.value):
            raise ValueError(f"cannot write the non-finite number {e.value} in an expression")
        return repr(e.value) if e.value >= 0 else f"({e.value!r})"
    if isinstance(e, Var):
        return e.name
    if isinstance(e, Unary):
        return f"({e.op}{unparse(e.operand)})"
    if isinstance(e, Binary):
        return f"({unparse(e.left)} {e.op} {unparse(e.right)})"
    if isinstance(e, Call):
        return f"{e.func}(" + ", ".join(unparse(a) for a in e.args) + ")"
    raise TypeError(f"not an expression node: {e!r}")


def _controller(g) -> dict[str, object]:
    """The ``[subsystems.controller]`` fields of one subsystem's gains, in file order."""
    if isinstance(g, ProposedGains):
        return {
            "type": g.kind,
            "D": g.D,
            "b": list(g.b),
            "alpha": list(g.alpha),
            "kappa": list(g.kappa),
            "delta": g.delta,
            "rho": g.rho,
            "sigma": g.sigma,
            "k": list(g.k),
            "xhat0": list(g.xhat0),
            "Pihat0": g.Pihat0,
        }
    if isinstance(g, DominationGains):
        rows: dict[str, object] = {"type": "domination"}
        if g.L is not None:
            rows["L"] = g.L
        rows |= {"a": list(g.a), "c": list(g.c), "xhat0": list(g.xhat0)}
        return rows
    raise TypeError(f"unknown controller gains {type(g).__name__}")


def _text(text: str, tree: Expr) -> str:
    return text if text and text != "<replaced>" else unparse(tree)


def _table(rows: dict[str, object]) -> tomlkit.items.Table:
    table = tomlkit.table()
    for key, value in rows.items():
        table.add(key, value)
    return table


def scenario_to_toml(scenario: Scenario, header: str = "") -> str:
    """The scenario as TOML text that :func:`resilient_dsc.load_scenario` reads back equal.

    ``header`` is written as ``#`` comment lines at the top. Scenarios with real-loop keys
    (``sample_period``, ``sensor``, ``actuator``, ``fault``) are refused rather than
    written without them.
    """
    if dict(scenario.options).get("realloop") is not None:
        raise InputError(
            f"{scenario.source}: sample_period/sensor/actuator/fault: writing real-loop keys is "
            "not supported; remove them from the scenario before --suggest and add them back "
            "to the suggested file"
        )
    doc = tomlkit.document()
    for line in header.splitlines():
        doc.add(tomlkit.comment(line))
    doc.add("name", scenario.name)
    doc.add("description", scenario.description)
    doc.add("horizon", float(scenario.horizon))
    doc.add("output_step", float(scenario.output_step))
    if scenario.constants:
        doc.add("constants", _table({k: float(v) for k, v in scenario.constants}))
    fmu = scenario.plant_fmu
    if fmu is not None:  # a plant FMU: [plant] (absolute path) and order/input/output
        plant = _table({"fmu": fmu.path, "interface": fmu.interface})
        if fmu.start:
            plant.add("start", _table({n: float(v) for n, v, _ in fmu.start}))
        doc.add("plant", plant)
    subsystems = tomlkit.aot()
    for i, s in enumerate(scenario.subsystems):
        if fmu is not None:
            sub = _table(
                {
                    "order": s.model.n,
                    "input": fmu.inputs[i],
                    "output": fmu.outputs[i],
                    "sensitivity": _text(s.sensitivity_text, s.model.sensitivity),
                }
            )
            sub.add("controller", _table(_controller(s.controller)))
            subsystems.append(sub)
            continue
        texts = s.psi_text or [""] * s.model.n
        psi = tomlkit.array()
        psi.extend(_text(t, e) for t, e in zip(texts, s.model.psi, strict=True))
        psi.multiline(True)
        sub = _table(
            {
                "x0": [float(v) for v in s.model.x0],
                "sensitivity": _text(s.sensitivity_text, s.model.sensitivity),
                "psi": psi,
            }
        )
        sub.add("controller", _table(_controller(s.controller)))
        subsystems.append(sub)
    doc.add("subsystems", subsystems)
    if scenario.solver:
        doc.add("solver", _table(dict(scenario.solver)))
    return tomlkit.dumps(doc)


def write_scenario(scenario: Scenario, path: str | Path, header: str = "") -> Path:
    """Write :func:`scenario_to_toml` to ``path`` (UTF-8) and return the path."""
    path = Path(path)
    write_text(path, scenario_to_toml(scenario, header))  # atomic: never a torn scenario
    return path
