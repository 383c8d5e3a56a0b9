"""Sampled-data controller (RK4 over one period, ZOH) against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from resilient_dsc import simulate
from resilient_dsc.control import DominationGains, make_controller
from resilient_dsc.realloop import SampledController
from resilient_dsc.scenarios.schema import scenario_from_dict

from .helpers import linear_chain


def _domination_matrices(L, a, c):
    """d xh/dt = M xh + Ny y and u = K xh for the linear controller of docs/method.md §6 (n = 2)."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([0.0, 1.0])
    K = -np.array([L**2 * c[0], L * c[1]])
    Ny = np.array([L * a[0], L**2 * a[1]])
    M = A - np.outer(Ny, [1.0, 0.0]) + np.outer(B, K)
    return M, Ny, K


def _rk4_matrices(M, Ny, h):
    """One RK4 step of d s/dt = M s + Ny y (y constant): s+ = P s + Q y."""
    n = M.shape[0]
    P = (
        np.eye(n)
        + h * M
        + (h * M) @ (h * M) / 2
        + np.linalg.matrix_power(h * M, 3) / 6
        + (np.linalg.matrix_power(h * M, 4) / 24)
    )
    # the same polynomial applied to the constant input: phi(hM) h Ny with phi(z) = (P - I)/z
    S = h * (np.eye(n) + h * M / 2 + (h * M) @ (h * M) / 6 + np.linalg.matrix_power(h * M, 3) / 24)
    return P, S @ Ny


def test_step_initialises_returns_current_law_and_advances_by_rk4():
    g = DominationGains(n=2, L=3.0)
    ctrl = SampledController(make_controller(g), 0.002)
    M, Ny, K = _domination_matrices(3.0, g.a, g.c)
    P, Q = _rk4_matrices(M, Ny, 0.002)
    ys = [0.7, 0.65, 0.5, -0.1, 0.3]
    s = np.zeros(2)
    for k, y in enumerate(ys):
        u = ctrl.step(0.002 * k, y)
        assert u == pytest.approx(K @ s, abs=1e-13)  # u from the state *before* the update
        s = P @ s + Q * y
        np.testing.assert_allclose(ctrl.state, s, rtol=1e-12, atol=1e-13)
    ctrl.reset()
    assert ctrl.state is None


def test_first_step_uses_init_of_y0_for_proposed():
    from resilient_dsc import load_scenario

    g = load_scenario("example2").subsystems[0].controller
    c = make_controller(g)
    sc = SampledController(c, 0.001)
    u = sc.step(0.0, 0.7)
    s0 = c.init(0.7)
    d = np.empty_like(s0)
    assert u == c.rhs(0.0, 0.7, s0, d)  # same law, same state: identical number


def test_linear_loop_matches_exact_zoh_discretisation():
    """Double integrator + linear controller: plant by exp(A Ts), controller by RK4 polynomial."""
    Ts, L = 0.01, 2.0
    sc = scenario_from_dict(linear_chain(L), source="chain")
    r = simulate(sc, sample_period=Ts, output_step=Ts)
    assert r.ok
    g = sc.subsystems[0].controller
    M, Ny, K = _domination_matrices(L, g.a, g.c)
    P, Q = _rk4_matrices(M, Ny, Ts)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    Aug = np.zeros((3, 3))
    Aug[:2, :2], Aug[1, 2] = A, 1.0
    E = expm(Aug * Ts)
    Ad, Bd = E[:2, :2], E[:2, 2]
    x, s = np.array([0.5, -0.2]), np.zeros(2)
    last = r.t.size - 1  # t = T: carries the last hold's controller state and u
    for k in range(last):
        assert r.t[k] == pytest.approx(k * Ts)
        np.testing.assert_allclose([r["x1_1"][k], r["x1_2"][k]], x, atol=1e-10)
        np.testing.assert_allclose([r["xhat1_1"][k], r["xhat1_2"][k]], s, atol=1e-12)
        u = K @ s
        assert r["u1"][k] == pytest.approx(u, abs=1e-12)
        x, s = Ad @ x + Bd * u, P @ s + Q * x[0]
    np.testing.assert_allclose([r["x1_1"][last], r["x1_2"][last]], x, atol=1e-10)
    assert r["u1"][last] == r["u1"][last - 1]


def test_u_is_piecewise_constant_between_samples():
    r = simulate("example2", horizon=0.1, output_step=0.001, sample_period=0.005)
    u = r["u1"]
    for k in range(20):
        seg = u[5 * k : 5 * k + 5]
        assert np.all(seg == seg[0])
    assert len(set(u[::5].tolist())) > 10


def test_sampled_data_converges_to_continuous_with_order_one():
    """ZOH: error in x at t = 1 s falls like Ts^p with p ~ 1 (fitted over Ts = 4..0.5 ms)."""
    T = 1.0
    ref = simulate("example2", backend="reference", horizon=T)
    names = [f"x{i}_{j}" for i in (1, 2, 3) for j in (1, 2)]
    periods = [0.004, 0.002, 0.001, 0.0005]
    errs = []
    for Ts in periods:
        r = simulate("example2", horizon=T, sample_period=Ts)
        errs.append(max(np.abs(r[n] - ref[n]).max() for n in names))
    p = np.polyfit(np.log(periods), np.log(errs), 1)[0]
    assert 0.85 < p < 1.15, (p, errs)
    assert errs[-1] < 0.05


def test_divergence_is_reported_with_subsystem_signal_and_time():
    r = simulate("example1", horizon=3.0, sample_period=0.01, divergence_bound=1e3)
    assert r.status == "diverged"
    assert r.failure["subsystem"] in (1, 2)
    assert r.message.startswith("diverged: subsystem ")
    assert "at t = " in r.message and math.isfinite(r.failure["time"])
    assert r.t[-1] == pytest.approx(r.failure["time"])


def test_bad_sample_period_is_refused():
    with pytest.raises(ValueError, match="sample period must be > 0"):
        SampledController(make_controller(DominationGains(n=2, L=2.0)), 0.0)
