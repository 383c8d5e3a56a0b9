"""The control laws against the plain re-derivation in ``_plain_laws`` (method §2, §3, §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _plain_laws import domination, one_based, proposed, proposed_init
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc.control import (
    DominationController,
    DominationGains,
    GainError,
    ProposedController,
    ProposedGains,
)
from resilient_dsc.control.laws import tanh2_over_z

HURWITZ_B = {2: (2.0, 1.0), 3: (3.0, 3.0, 1.0), 4: (4.0, 6.0, 4.0, 1.0), 5: (5, 10, 10, 5, 1)}


def random_gains(n: int, rng: np.random.Generator) -> ProposedGains:
    return ProposedGains(
        D=float(rng.uniform(1, 4)),
        b=HURWITZ_B[n],
        alpha=tuple(rng.uniform(0.5, 8, n)),
        kappa=tuple(rng.uniform(0.005, 0.1, n - 1)),
        delta=float(rng.uniform(0.3, 2)),
        rho=float(rng.uniform(1, 60)),
        sigma=float(rng.uniform(1e-6, 1e-2)),
        k=tuple(rng.uniform(0, 5, n)),
    )


def plain_eval(g: ProposedGains, y: float, state: np.ndarray):
    n = g.n
    xh = one_based(state[:n])
    nubar = {j: float(state[n + j - 2]) for j in range(2, n + 1)}
    kappa = {j: g.kappa[j - 2] for j in range(2, n + 1)}
    return proposed(
        g.D,
        one_based(g.b),
        one_based(g.alpha),
        kappa,
        g.delta,
        g.rho,
        g.sigma,
        one_based(g.k),
        y,
        xh,
        nubar,
        float(state[2 * n - 1]),
    )


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_proposed_matches_plain_derivation(n):
    rng = np.random.default_rng(n)
    for _ in range(50):
        g = random_gains(n, rng)
        ctrl = ProposedController(g)
        state = rng.normal(0, 2, 2 * n)
        state[-1] = abs(state[-1])
        y = float(rng.normal(0, 1.5))
        ds = np.empty(2 * n)
        u = ctrl.rhs(0.0, y, state, ds)
        u_ref, dxh, dnubar, dPi = plain_eval(g, y, state)
        expected = [dxh[j] for j in range(1, n + 1)] + [dnubar[j] for j in range(2, n + 1)]
        expected.append(dPi)
        scale = 1 + abs(u_ref)
        assert abs(u - u_ref) <= 1e-12 * scale
        np.testing.assert_allclose(ds, expected, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_initialisation_zeroes_filter_terms(n):
    """docs/method.md §3: nubar_j(0) = nu_j(0), so d nubar/dt = 0 at t = 0 whatever y(0), xh(0)."""
    rng = np.random.default_rng(10 + n)
    g = random_gains(n, rng)
    xh0 = tuple(rng.normal(0, 1, n))
    g = ProposedGains(**{**g.__dict__, "xhat0": xh0, "Pihat0": 0.7})
    ctrl = ProposedController(g)
    y0 = 0.63
    state = ctrl.init(y0)
    nubar_ref = proposed_init(g.D, one_based(g.b), one_based(g.alpha), y0, one_based(xh0), 0.7)
    np.testing.assert_allclose(state[n : 2 * n - 1], [nubar_ref[j] for j in range(2, n + 1)])
    ds = np.empty(2 * n)
    ctrl.rhs(0.0, y0, state, ds)
    np.testing.assert_allclose(ds[n : 2 * n - 1], 0.0, atol=1e-12)
    assert state[-1] == 0.7 and tuple(state[:n]) == xh0


def test_nonadaptive_freezes_pihat():
    g = ProposedGains(
        D=2,
        b=(2, 1),
        alpha=(4, 1.5),
        kappa=0.01,
        delta=1,
        rho=50,
        sigma=1e-5,
        k=(0, 1),
        Pihat0=3.0,
        adaptive=False,
    )
    ctrl = ProposedController(g)
    state = ctrl.init(0.5)
    assert state[-1] == 0.0
    ds = np.empty(4)
    ctrl.rhs(0.0, 0.5, state, ds)
    assert ds[-1] == 0.0 and ctrl.kind == "nonadaptive"


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_domination_matches_plain_derivation(n):
    rng = np.random.default_rng(100 + n)
    g = DominationGains(n=n, L=float(rng.uniform(1, 5)))
    ctrl = DominationController(g)
    xh = rng.normal(0, 1, n)
    y = 0.3
    ds = np.empty(n)
    u = ctrl.rhs(0.0, y, xh, ds)
    u_ref, dxh = domination(g.L, one_based(g.a), one_based(g.c), y, one_based(xh))
    assert u == pytest.approx(u_ref, rel=1e-13, abs=1e-13)
    np.testing.assert_allclose(ds, [dxh[j] for j in range(1, n + 1)], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_domination_default_poles_at_minus_L(n):
    """Defaults a = C(n, j), c = C(n, j-1): observer and state feedback poles all at -L."""
    L = 2.5
    g = DominationGains(n=n, L=L)
    # closed loop of the chain of integrators under u = -sum L^{n-j+1} c_j x_j
    A = np.diag(np.ones(n - 1), 1)
    A[-1, :] = [-(L ** (n - j + 1)) * g.c[j - 1] for j in range(1, n + 1)]
    poles = np.linalg.eigvals(A)
    np.testing.assert_allclose(poles.real, -L, atol=1e-2 * L)
    obs = np.diag(np.ones(n - 1), 1)
    obs[:, 0] = [-(L**j) * g.a[j - 1] for j in range(1, n + 1)]
    np.testing.assert_allclose(np.linalg.eigvals(obs).real, -L, atol=1e-2 * L)


# ------------------------------------------------------------------ z -> 0 limit of (35)
def test_tanh2_over_z_limit_and_smoothness():
    for delta in (0.1, 1.0, 3.0):
        assert tanh2_over_z(0.0, delta) == 0.0
        # near zero it equals z/delta^2 to first order, continuously on both sides
        for z in (1e-300, 1e-12, 1e-8, -1e-8, 5e-5 * delta, -5e-5 * delta):
            assert tanh2_over_z(z, delta) == pytest.approx(z / delta**2, rel=1e-8, abs=1e-300)
        # across the series/closed-form switch the function is continuous to rounding
        w = 1e-4
        lo, hi = tanh2_over_z(w * delta * (1 - 1e-12), delta), tanh2_over_z(w * delta, delta)
        # f is ~linear here, so f(z(1 - eps)) = f(z)(1 - eps): no jump at the switch
        assert abs(lo - hi * (1 - 1e-12)) <= 1e-15 * abs(hi)
        for z in np.linspace(-3, 3, 61):
            if z != 0:
                assert tanh2_over_z(z, delta) == pytest.approx(
                    math.tanh(z / delta) ** 2 / z, rel=1e-14
                )


@settings(max_examples=200, deadline=None)
@given(z=st.floats(-1e-3, 1e-3, allow_nan=False), delta=st.floats(0.05, 5))
def test_tanh2_over_z_series_accuracy(z, delta):
    """Series branch against a high-precision evaluation (mpmath-free: tanh via exp)."""
    from fractions import Fraction

    got = tanh2_over_z(z, delta)
    if z == 0:
        assert got == 0.0
        return
    w = z / delta
    # tanh(w) = w - w^3/3 + 2w^5/15 - 17w^7/315 (|w| <= 0.02 here), in exact rationals
    W = Fraction(w)
    th = W - W**3 / 3 + 2 * W**5 / 15 - 17 * W**7 / 315
    exact = float(th * th / Fraction(z))
    assert got == pytest.approx(exact, rel=1e-13)


def test_law_at_exactly_zero_surface_uses_the_z0_branch():
    """z_n = 0 exactly: u equals the z_{i,n} == 0 branch of (35)."""
    g = ProposedGains(
        D=3,
        b=(3, 3, 1),
        alpha=(5, 4.5, 7.5),
        kappa=0.01,
        delta=1,
        rho=50,
        sigma=1e-5,
        k=(0.7, 1.3, 5),
    )
    state = np.array([0.1, -0.2, 0.3, 0.05, 0.3, 0.4])  # xh_3 = nubar_3 -> z_3 = 0
    ds = np.empty(6)
    u = ProposedController(g).rhs(0.0, 0.2, state, ds)
    u_ref, *_ = plain_eval(g, 0.2, state)
    assert u == pytest.approx(u_ref, rel=1e-14)


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"b": (1.0, -1.0)}, "b"),
        ({"b": (1.0, 1.0, 5.0)}, "b"),  # s^3+s^2+s+5: not Hurwitz
        ({"D": 0.5}, "D"),
        ({"alpha": (1.0, -1.0)}, "alpha"),
        ({"alpha": (1.0,)}, "alpha"),
        ({"kappa": -0.1}, "kappa"),
        ({"delta": 0.0}, "delta"),
        ({"rho": 0.0}, "rho"),
        ({"sigma": -1.0}, "sigma"),
        ({"k": (0.0, -1.0)}, "k"),
        ({"b": (1.0,), "alpha": (1.0,), "k": (1.0,)}, "order"),
    ],
)
def test_gains_validated_with_field_named(changes, field):
    base = dict(D=2, b=(2, 1), alpha=(4, 1.5), kappa=0.01, delta=1, rho=50, sigma=1e-5, k=(0, 1))
    with pytest.raises(GainError) as info:
        ProposedGains(**{**base, **changes})
    assert info.value.field == field


def test_non_hurwitz_message_names_the_root():
    with pytest.raises(GainError, match=r"not Hurwitz.*root"):
        ProposedGains(
            D=2, b=(1, 1, 5), alpha=(1, 1, 1), kappa=0.01, delta=1, rho=1, sigma=1e-5, k=(0, 0, 0)
        )
