"""Write a :class:`~resilient_dsc.scenarios.Scenario` back to the scenario TOML format.

The standard library reads TOML (:mod:`tomllib`) but does not write it; this is a small,
complete serializer for the flat layout of ``scenarios/data/example1.toml``: top-level
scalars, ``[constants]``, one ``[[subsystems]]`` table per subsystem with its
``[subsystems.controller]``, and ``[solver]``. Floats are written with ``repr`` (exact round
trip), strings as TOML basic strings with escapes. Expressions are written as the user's text
when it is known, otherwise reconstructed from the tree (:func:`unparse`).
"""

from __future__ import annotations

import math
from pathlib import Path

from ..control.gains import DominationGains, ProposedGains
from ..errors import InputError
from ..scenarios import Scenario
from ..scenarios.expr import Binary, Call, Expr, Num, Unary, Var


def toml_string(s: str) -> str:
    """A TOML basic string (double quotes; backslash, quote and control characters escaped)."""
    out = ['"']
    for ch in s:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def toml_value(v) -> str:
    """A TOML value: bool, int, float (exact ``repr``), str or list of these."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def toml_key(k: str) -> str:
    """A bare key when allowed, else a quoted one."""
    if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k):
        return k
    return toml_string(k)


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


def _controller(g) -> list[tuple[str, object]]:
    if isinstance(g, ProposedGains):
        rows: list[tuple[str, object]] = [
            ("type", g.kind),
            ("D", g.D),
            ("b", list(g.b)),
            ("alpha", list(g.alpha)),
            ("kappa", list(g.kappa)),
            ("delta", g.delta),
            ("rho", g.rho),
            ("sigma", g.sigma),
            ("k", list(g.k)),
            ("xhat0", list(g.xhat0)),
            ("Pihat0", g.Pihat0),
        ]
        return rows
    if isinstance(g, DominationGains):
        rows = [("type", "domination")]
        if g.L is not None:
            rows.append(("L", g.L))
        rows += [("a", list(g.a)), ("c", list(g.c)), ("xhat0", list(g.xhat0))]
        return rows
    raise TypeError(f"unknown controller gains {type(g).__name__}")


def _text(text: str, tree: Expr) -> str:
    return text if text and text != "<replaced>" else unparse(tree)


def scenario_to_toml(scenario: Scenario, header: str = "") -> str:
    """The scenario as TOML text that :func:`resilient_dsc.load_scenario` reads back equal.

    ``header`` is written as ``#`` comment lines at the top. Scenarios with real-loop keys
    (``sample_period``, ``sensor``, ``actuator``, ``fault``; issue 6) are refused rather than
    written without them.
    """
    if dict(scenario.options).get("realloop") is not None:
        raise InputError(
            f"{scenario.source}: sample_period/sensor/actuator/fault: writing real-loop keys is "
            "not supported; remove them from the scenario before --suggest and add them back "
            "to the suggested file"
        )
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    top = [
        ("name", scenario.name),
        ("description", scenario.description),
        ("horizon", float(scenario.horizon)),
        ("output_step", float(scenario.output_step)),
    ]
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in top]
    if scenario.constants:
        lines += ["", "[constants]"]
        lines += [f"{toml_key(k)} = {toml_value(float(v))}" for k, v in scenario.constants]
    for s in scenario.subsystems:
        psi = [
            _text(t, e) for t, e in zip(s.psi_text or [""] * s.model.n, s.model.psi, strict=True)
        ]
        lines += [
            "",
            "[[subsystems]]",
            f"x0 = {toml_value([float(v) for v in s.model.x0])}",
            f"sensitivity = {toml_value(_text(s.sensitivity_text, s.model.sensitivity))}",
            "psi = [",
        ]
        lines += [f"  {toml_value(p)}," for p in psi]
        lines += ["]", "[subsystems.controller]"]
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in _controller(s.controller)]
    if scenario.solver:
        lines += ["", "[solver]"]
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in scenario.solver]
    return "\n".join(lines) + "\n"


def write_scenario(scenario: Scenario, path: str | Path, header: str = "") -> Path:
    """Write :func:`scenario_to_toml` to ``path`` (UTF-8) and return the path."""
    path = Path(path)
    path.write_text(scenario_to_toml(scenario, header), encoding="utf-8")
    return path
