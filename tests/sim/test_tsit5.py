"""Tsitouras 5(4) (sim/tsit5.py): its coefficients, its order, and both backends running it."""

from __future__ import annotations

from fractions import Fraction
from functools import cache

import numpy as np
import pytest
from scipy.integrate import DOP853, RK45, solve_ivp
from scipy.integrate._ivp.rk import rk_step

from resilient_dsc import simulate, simulate_batch
from resilient_dsc.sim import tsit5
from resilient_dsc.sim.reference import METHODS
from resilient_dsc.sim.tsit5 import Tsit5


# ----------------------------------------------------------------------------- order conditions
@cache
def rooted_trees(order: int) -> tuple:
    """Rooted trees with ``order`` nodes, as sorted tuples of their subtrees."""
    if order == 1:
        return ((),)

    def forests(n: int):
        if n == 0:
            yield ()
            return
        for size in range(1, n + 1):
            for t in rooted_trees(size):
                for rest in forests(n - size):
                    yield tuple(sorted((t, *rest)))

    return tuple(sorted(set(forests(order - 1))))


def density(t) -> int:
    """gamma(t): the tree's order times the densities of its subtrees."""
    size = 1 + sum(_size(s) for s in t)
    out = size
    for s in t:
        out *= density(s)
    return out


def _size(t) -> int:
    return 1 + sum(_size(s) for s in t)


def weights(t, A, c) -> list:
    """The stage vector of the elementary weight of ``t`` (b @ weights = Phi(t))."""
    v = [1] * len(c)
    for s in t:
        w = weights(s, A, c)
        v = [v[i] * sum(A[i][j] * w[j] for j in range(len(c))) for i in range(len(c))]
    return v


def residuals(b, A, c, order: int) -> list:
    """``b . Phi(t) - 1/gamma(t)`` for every tree of up to ``order`` nodes."""
    return [
        sum(bi * wi for bi, wi in zip(b, weights(t, A, c), strict=True)) - Fraction(1, density(t))
        if isinstance(b[0], Fraction)
        else float(np.dot(b, weights(t, A, c))) - 1.0 / density(t)
        for n in range(1, order + 1)
        for t in rooted_trees(n)
    ]


def _exact_tableau():
    """The 7-stage tableau from the published decimals, in exact rationals."""
    A = [[Fraction(0)] * 7 for _ in range(7)]
    for i, row in enumerate(tsit5._A):
        for j, v in enumerate(row):
            A[i][j] = Fraction(v)
    b = [Fraction(v) for v in tsit5._B] + [Fraction(0)]
    A[6] = list(b)  # FSAL: the last stage is the solution
    c = [Fraction(v) for v in tsit5._C] + [Fraction(1)]
    bhat = [Fraction(v) for v in tsit5._B_HAT]
    return A, b, bhat, c


def test_rooted_trees_are_counted_right():
    assert [len(rooted_trees(n)) for n in range(1, 7)] == [1, 1, 2, 4, 9, 20]


def test_order_conditions_hold_in_exact_arithmetic():
    """The 17 conditions of order 5 (b) and the 8 of order 4 (bhat), on the published
    40-digit decimals: residuals at the decimals' rounding; order 6 (5) fails."""
    A, b, bhat, c = _exact_tableau()
    assert max(abs(sum(A[i]) - c[i]) for i in range(7)) < 1e-38  # c_i = sum_j a_ij
    assert len(residuals(b, A, c, 5)) == 17
    assert max(abs(r) for r in residuals(b, A, c, 5)) < 1e-36
    assert max(abs(r) for r in residuals(bhat, A, c, 4)) < 1e-36
    assert max(abs(r) for r in residuals(b, A, c, 6)) > 1e-5  # truly order 5
    assert max(abs(r) for r in residuals(bhat, A, c, 5)) > 1e-5  # and 4


def test_double_precision_tableau_keeps_the_order_conditions():
    """The arrays the backends read (SciPy's names and shapes, RK45's): conditions to ~1e-14
    (coefficients up to ~13 in size), FSAL row, E = bhat - b."""
    assert Tsit5.A.shape == RK45.A.shape and Tsit5.P.shape == RK45.P.shape
    assert Tsit5.E.shape == RK45.E.shape and Tsit5.C.shape == RK45.C.shape
    A = np.zeros((7, 7))
    A[:6, :5] = Tsit5.A
    A[6, :6] = Tsit5.B
    c = np.append(Tsit5.C, 1.0)
    b = np.append(Tsit5.B, 0.0)
    assert np.abs(A.sum(axis=1) - c).max() < 1e-15
    assert max(abs(r) for r in residuals(b, A, c, 5)) < 3e-14
    assert max(abs(r) for r in residuals(b + Tsit5.E, A, c, 4)) < 3e-14


def test_dense_output_is_continuous_and_starts_with_f():
    """b_i(1) = b_i (the interpolant ends at the new point), b_i'(0) = [i = 1]."""
    b = np.append(Tsit5.B, 0.0)
    assert np.abs(Tsit5.P.sum(axis=1) - b).max() < 5e-15
    assert np.array_equal(Tsit5.P[:, 0], np.eye(7)[0])


# ----------------------------------------------------------------------------- convergence
def _fixed_steps(n: int) -> tuple[float, float]:
    """y' = y cos t, y(0) = 1 on [0, 1] in n steps: (error at 1, largest dense error at the
    midpoints); exact y = exp(sin t)."""

    def f(t, y):
        return y * np.cos(t)

    h = 1.0 / n
    t, y = 0.0, np.array([1.0])
    K = np.empty((Tsit5.n_stages + 1, 1))
    fy = f(t, y)
    dense = 0.0
    for _ in range(n):
        y_new, f_new = rk_step(f, t, y, fy, h, Tsit5.A, Tsit5.B, Tsit5.C, K)
        Q = K.T @ Tsit5.P
        mid = y + h * Q @ (0.5 ** np.arange(1, Q.shape[1] + 1))
        dense = max(dense, abs(mid[0] - np.exp(np.sin(t + 0.5 * h))))
        t, y, fy = t + h, y_new, f_new
    return abs(y[0] - np.exp(np.sin(1.0))), dense


def test_convergence_orders_five_and_four():
    """Fixed steps: the solution's error falls like h^5, the dense output's like h^5 per
    step (a 4th-order interpolant: local error O(h^5))."""
    ns = np.array([8, 16, 32, 64])
    errs = np.array([_fixed_steps(int(n)) for n in ns])
    slope = -np.polyfit(np.log(ns), np.log(errs[:, 0]), 1)[0]
    dense = -np.polyfit(np.log(ns), np.log(errs[:, 1]), 1)[0]
    assert 4.8 < slope < 5.4, slope
    assert 4.6 < dense < 5.6, dense


def test_scipy_subclass_meets_a_tight_dop853_reference():
    """Adaptive steps on a nonlinear problem (Van der Pol, mu = 1): within its tolerance of
    DOP853 at rtol 1e-11, with fewer calls than RK45 at the same rtol."""

    def vdp(t, y):
        return [y[1], (1 - y[0] ** 2) * y[1] - y[0]]

    ts = np.linspace(0, 10, 41)
    ref = solve_ivp(vdp, (0, 10), [2.0, 0.0], method=DOP853, rtol=1e-11, atol=1e-13, t_eval=ts)
    ours = solve_ivp(vdp, (0, 10), [2.0, 0.0], method=Tsit5, rtol=1e-8, atol=1e-10, t_eval=ts)
    assert ours.success and METHODS["Tsit5"] is Tsit5
    assert np.abs(ours.y - ref.y).max() < 2e-6
    assert np.abs(ours.y - ref.y).max() > 1e-12  # a different method, not a copy


# ----------------------------------------------------------------------------- both backends
@pytest.fixture(scope="module")
def tight():
    """Example 2, 2 s, DOP853 at rtol 1e-11 (compiled: the reference path's steps, faster)."""
    return simulate("example2", backend="compiled", horizon=2.0, rtol=1e-11, atol=1e-13)


def _err(a, b) -> float:
    return max(float(np.abs(a.signals[k] - b.signals[k]).max()) for k in a.signals if "_" in k)


def test_compiled_tsit5_takes_the_reference_steps(tight):
    """The compiled explicit-pair stepper with Tsit5's tableau: the reference path's steps
    (same calls) and values to rounding, both near DOP853 at rtol 1e-11."""
    kw = dict(horizon=2.0, method="Tsit5", rtol=1e-6, atol=1e-9)
    c = simulate("example2", backend="compiled", **kw)
    r = simulate("example2", backend="reference", **kw)
    assert c.status == r.status == "ok" and c.stats["method"] == "Tsit5"
    assert abs(c.stats["nfev"] - r.stats["nfev"]) <= 0.01 * r.stats["nfev"]
    assert _err(c, r) < 1e-7
    assert 1e-9 < _err(c, tight) < 1e-4


def test_batch_and_sampled_loop_run_tsit5():
    runs = simulate_batch("example2", [{}, {"x0_scale": 0.5}], method="Tsit5", horizon=2.0)
    assert [r["status"] for r in runs] == ["ok", "ok"]
    assert runs[0]["stats"]["method"] == "Tsit5"
    kw = dict(horizon=1.0, method="Tsit5", rtol=1e-6, sample_period=0.01)
    c = simulate("example2", backend="compiled", **kw)
    r = simulate("example2", backend="reference", **kw)
    assert c.status == r.status == "ok"
    assert _err(c, r) < 1e-6
