"""C source from the safe expression trees of :mod:`resilient_dsc.expr`.

:func:`emit_c` walks the tree (:class:`~resilient_dsc.expr.Num`, ``Var``,
``Unary``, ``Binary``, ``Call``) and writes C99 from its nodes only: numbers as exact double
literals, variables as caller-chosen slot expressions, operators, and functions from the fixed
table :data:`C_FUNCTIONS`. No text of the scenario file is copied into the C source.

The arithmetic follows :func:`resilient_dsc.expr.emit` (the Python the simulator
runs): ``a**2`` is ``a*a``, ``a**1`` is ``a``, other powers are ``pow`` (NaN for a negative
base with a fractional exponent, as ``_pow``), ``sign`` is the helper :data:`SIGN_HELPER`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..expr import FUNCTIONS, Binary, Call, Expr, Num, Unary, Var

#: grammar function -> C template (``<math.h>`` plus the ``rdsc_sign`` helper)
C_FUNCTIONS: dict[str, str] = {
    "sin": "sin({0})",
    "cos": "cos({0})",
    "tan": "tan({0})",
    "exp": "exp({0})",
    "log": "log({0})",
    "ln": "log({0})",
    "sqrt": "sqrt({0})",
    "abs": "fabs({0})",
    "tanh": "tanh({0})",
    "sinh": "sinh({0})",
    "cosh": "cosh({0})",
    "atan": "atan({0})",
    "atan2": "atan2({0}, {1})",
    "min": "rdsc_min({0}, {1})",
    "max": "rdsc_max({0}, {1})",
    "sign": "rdsc_sign({0})",
}

#: helpers the emitted C may call (expr.py: _sign, and Python's min, max)
_HELPERS = {
    "rdsc_sign": "static double rdsc_sign(double v) "
    "{ return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }",
    "rdsc_min": "static double rdsc_min(double a, double b) { return b < a ? b : a; }",
    "rdsc_max": "static double rdsc_max(double a, double b) { return b > a ? b : a; }",
}


def helpers_for(code: str) -> str:
    """Definitions of the helpers ``code`` calls (none unused: the C compiles with -Werror)."""
    return "".join(text + "\n" for name, text in _HELPERS.items() if f"{name}(" in code)


class CEmitError(ValueError):
    """A tree node the C emitter has no translation for."""


def c_number(v: float) -> str:
    """An exact C double literal (``repr`` digits); non-finite values as C99 macros."""
    if math.isnan(v):
        return "(NAN)"
    if math.isinf(v):
        return "(INFINITY)" if v > 0 else "(-INFINITY)"
    text = repr(float(v))
    return f"({text if any(ch in text for ch in '.eE') else text + '.0'})"


def emit_c(expr: Expr, slots: Mapping[str, str]) -> str:
    """C99 expression for ``expr`` with each variable replaced by ``slots[name]``."""
    if isinstance(expr, Num):
        return c_number(expr.value)
    if isinstance(expr, Var):
        if expr.name not in slots:
            raise CEmitError(f"variable {expr.name!r} has no C slot")
        return slots[expr.name]
    if isinstance(expr, Unary):
        if expr.op not in "+-":
            raise CEmitError(f"unary operator {expr.op!r}")
        return f"({expr.op}{emit_c(expr.operand, slots)})"
    if isinstance(expr, Binary):
        left, right = emit_c(expr.left, slots), emit_c(expr.right, slots)
        if expr.op == "**":
            if isinstance(expr.right, Num) and expr.right.value == 2.0:
                return f"({left} * {left})"
            if isinstance(expr.right, Num) and expr.right.value == 1.0:
                return left
            return f"pow({left}, {right})"
        if expr.op not in ("+", "-", "*", "/"):
            raise CEmitError(f"binary operator {expr.op!r}")
        return f"({left} {expr.op} {right})"
    if isinstance(expr, Call):
        template = C_FUNCTIONS.get(expr.func)
        if template is None or expr.func not in FUNCTIONS:
            raise CEmitError(f"function {expr.func!r} has no C translation")
        if len(expr.args) != FUNCTIONS[expr.func][0]:
            raise CEmitError(f"{expr.func}() takes {FUNCTIONS[expr.func][0]} argument(s)")
        return template.format(*(emit_c(a, slots) for a in expr.args))
    raise CEmitError(f"unknown expression node {type(expr).__name__}")
