"""Quantitative robustness of an STL formula on a sampled run (discrete-time, offline).

Semantics, on the run's output grid ``t_0 < ... < t_{K-1}`` (bounds in seconds):

* predicate ``e1 < e2`` (or ``<=``): ``e2 - e1``; ``e1 > e2`` (or ``>=``): ``e1 - e2``;
* ``not``: ``-r``; ``and``: min; ``or``: max; ``a -> b``: ``max(-a, b)``;
* ``always[a:b] f`` at sample k: min of f over the samples j with
  ``t_k + a <= t_j <= t_k + b`` (1e-9 relative slack), truncated at the end of the run;
  an empty window gives +inf (``eventually``: max, empty -inf); no interval: to the end;
* ``f until[a:b] g`` at k: max over those j of ``min(g_j, min_{k <= m < j} f_m)``;

the robustness of the run is the value at ``t_0`` (T in a bound is the run's horizon). These
are the semantics of rtamt's discrete-time offline monitor (tested against it). All in numpy:
each window operator is a range-min query on a sparse table, O(K log K).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .syntax import (
    And,
    Const,
    Implies,
    Interval,
    Not,
    Num,
    Or,
    Pred,
    Sig,
    Temporal,
    Until,
)

_SLACK = 1e-9


def windows(t: np.ndarray, iv: Interval, T: float) -> tuple[np.ndarray, np.ndarray]:
    """For every sample k the samples [lo_k, hi_k) inside ``[t_k + a, t_k + b]``."""
    a, b = iv.lo.at(T), iv.hi.at(T)
    tol = _SLACK * max(1.0, abs(float(t[-1])) if t.size else 1.0)
    lo = np.searchsorted(t, t + a - tol, side="left")
    hi = np.searchsorted(t, t + b + tol, side="right")
    return lo, np.maximum(hi, lo)


def range_reduce(r: np.ndarray, lo: np.ndarray, hi: np.ndarray, least: bool) -> np.ndarray:
    """min (``least``) or max of ``r[lo_k:hi_k]`` for every k; empty ranges give +-inf."""
    fn = np.minimum if least else np.maximum
    empty = np.inf if least else -np.inf
    K = r.size
    length = hi - lo
    out = np.full(K, empty)
    if K == 0:
        return out
    top = int(length.max(initial=0))
    levels = [r]
    span = 1
    while 2 * span <= top:
        prev = levels[-1]
        nxt = prev.copy()
        nxt[: K - span] = fn(prev[: K - span], prev[span:])
        levels.append(nxt)
        span *= 2
    has = length > 0
    if not has.any():
        return out
    L = length[has]
    lev = np.floor(np.log2(L)).astype(np.int64)
    width = np.left_shift(1, lev)
    table = np.stack(levels)
    a = table[lev, lo[has]]
    b = table[lev, hi[has] - width]
    out[has] = fn(a, b)
    return out


def _suffix(r: np.ndarray, least: bool) -> np.ndarray:
    fn = np.minimum if least else np.maximum
    return fn.accumulate(r[::-1])[::-1].copy()


def expr_values(node, t: np.ndarray, signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """An arithmetic expression on the grid."""
    if isinstance(node, Num):
        return np.full(t.size, node.value)
    if isinstance(node, Sig):
        if node.name == "t":
            return np.asarray(t, dtype=float)
        return np.asarray(signals[node.name], dtype=float)
    args = [expr_values(a, t, signals) for a in node.args]
    op = node.op
    with np.errstate(all="ignore"):
        if op == "+":
            return args[0] + args[1]
        if op == "-":
            return args[0] - args[1]
        if op == "*":
            return args[0] * args[1]
        if op == "/":
            return args[0] / args[1]
        if op == "neg":
            return -args[0]
        if op == "abs":
            return np.abs(args[0])
        if op == "min":
            return np.minimum(args[0], args[1])
        return np.maximum(args[0], args[1])


def robustness_signal(
    node, t: np.ndarray, signals: Mapping[str, np.ndarray], T: float
) -> np.ndarray:
    """The robustness of ``node`` at every sample of ``t``."""
    if isinstance(node, Pred):
        a = expr_values(node.left, t, signals)
        b = expr_values(node.right, t, signals)
        return b - a if node.op in ("<", "<=") else a - b
    if isinstance(node, Const):
        return np.full(t.size, np.inf if node.value else -np.inf)
    if isinstance(node, Not):
        return -robustness_signal(node.arg, t, signals, T)
    if isinstance(node, And | Or):
        fn = np.minimum if isinstance(node, And) else np.maximum
        vals = [robustness_signal(a, t, signals, T) for a in node.args]
        out = vals[0]
        for v in vals[1:]:
            out = fn(out, v)
        return out
    if isinstance(node, Implies):
        a = robustness_signal(node.left, t, signals, T)
        return np.maximum(-a, robustness_signal(node.right, t, signals, T))
    if isinstance(node, Temporal):
        r = robustness_signal(node.arg, t, signals, T)
        least = node.op == "always"
        if node.interval is None:
            return _suffix(r, least)
        lo, hi = windows(t, node.interval, T)
        return range_reduce(r, lo, hi, least)
    if isinstance(node, Until):
        f = robustness_signal(node.left, t, signals, T)
        g = robustness_signal(node.right, t, signals, T)
        return _until(f, g, t, node.interval, T)
    raise TypeError(f"not a formula node: {node!r}")


def _until(f, g, t, iv, T) -> np.ndarray:
    K = f.size
    if iv is None:  # out_k = max(g_k, min(f_k, out_{k+1})), rtamt's recursion
        out = np.empty(K)
        nxt = -np.inf
        for k in range(K - 1, -1, -1):
            nxt = max(g[k], min(f[k], nxt))
            out[k] = nxt
        return out
    lo, hi = windows(t, iv, T)
    k = np.arange(K)
    out = np.full(K, -np.inf)
    prefix = np.full(K, np.inf)  # min f[k .. k+d-1]
    D = int((hi - k).max(initial=0))
    for d in range(D):
        j = k + d
        inside = (j >= lo) & (j < hi)
        if inside.any():
            jj = np.minimum(j, K - 1)
            cand = np.minimum(g[jj], prefix)
            out = np.where(inside, np.maximum(out, cand), out)
        shifted = np.full(K, np.inf)
        shifted[: K - d] = f[d:]
        prefix = np.minimum(prefix, shifted)
    return out


def robustness_at_start(node, t, signals, T: float) -> float:
    """The robustness of the run: the value at ``t_0``."""
    if t.size == 0:
        return float("-inf")
    return float(robustness_signal(node, np.asarray(t, dtype=float), signals, T)[0])
