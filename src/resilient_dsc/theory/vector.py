"""Vectorised evaluation of the safe expression trees of :mod:`resilient_dsc.expr`.

:func:`evaluate_array` interprets a tree on NumPy arrays (one value per sample point), so the
A2/A3 checks can evaluate psi_{i,m} and phi_i on many points at once. It walks the same tree
as :func:`resilient_dsc.expr.evaluate` (no user text is executed); undefined
operations give ``nan``/``inf`` instead of raising (log of a negative number, division by 0).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..expr import Binary, Call, Expr, Num, Unary, Var

#: tree function name -> NumPy implementation (same table as ``expr.FUNCTIONS``)
ARRAY_FUNCTIONS = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "ln": np.log,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "tanh": np.tanh,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "atan": np.arctan,
    "atan2": np.arctan2,
    "min": np.minimum,
    "max": np.maximum,
    "sign": np.sign,
}


def evaluate_array(expr: Expr, env: Mapping[str, np.ndarray], size: int) -> np.ndarray:
    """Value of ``expr`` at ``size`` points; ``env[name]`` is an array of shape (size,).

    Returns
    -------
    ndarray, shape (size,), float
    """
    with np.errstate(all="ignore"):
        out = _eval(expr, env)
    return np.broadcast_to(np.asarray(out, dtype=float), (size,)).copy()


def _eval(e: Expr, env):
    if isinstance(e, Num):
        return np.float64(e.value)
    if isinstance(e, Var):
        return np.asarray(env[e.name], dtype=float)
    if isinstance(e, Unary):
        v = _eval(e.operand, env)
        return -v if e.op == "-" else v
    if isinstance(e, Binary):
        a, b = _eval(e.left, env), _eval(e.right, env)
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        if e.op == "/":
            return np.true_divide(a, b)
        return np.power(a, b)
    if isinstance(e, Call):
        return ARRAY_FUNCTIONS[e.func](*(_eval(a, env) for a in e.args))
    raise TypeError(f"not an expression node: {e!r}")
