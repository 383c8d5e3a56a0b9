"""Closed-loop assembly: decentralisation (A1), observer error dynamics (5), independent RHS."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from _plain_laws import example2_closed_loop_rhs, example2_initial_state
from scipy.integrate import solve_ivp

from resilient_dsc import DominationGains, load_scenario, simulate
from resilient_dsc.control import make_controller
from resilient_dsc.sim import ClosedLoop, resolve_gains


def loop_for(name: str, controller: str | None = None) -> ClosedLoop:
    s = load_scenario(name)
    if controller == "domination":  # explicit L: no gain-rule runs in a unit test
        gains = [DominationGains(n=n, L=3.0) for n in s.orders]
    else:
        gains = resolve_gains(s, controller)
    return ClosedLoop(s.plant, [make_controller(g) for g in gains])


@pytest.mark.parametrize("name", ["example1", "example2"])
@pytest.mark.parametrize("controller", ["proposed", "nonadaptive", "domination"])
def test_controller_i_sees_only_its_own_y_t_and_state(name, controller):
    """Perturb every other signal: u_i and d(own state)/dt unchanged; change y_i: they move."""
    loop = loop_for(name, controller)
    rng = np.random.default_rng(0)
    X = rng.normal(0, 0.5, loop.n_states)
    t = 0.37
    off = loop.plant.offsets
    for i in range(loop.plant.N):
        own = slice(loop.ctrl_offsets[i], loop.ctrl_offsets[i + 1])
        x1 = off[i]
        base_u = loop.outputs(t, X)[0][i]
        base_d = loop.rhs(t, X)[own]
        for _ in range(5):
            Y = X + rng.normal(0, 1.0, X.size)
            Y[own] = X[own]
            Y[x1] = X[x1]  # y_i = phi_i(t) x_{i,1} unchanged
            assert loop.outputs(t, Y)[0][i] == base_u
            np.testing.assert_array_equal(loop.rhs(t, Y)[own], base_d)
        Z = X.copy()
        Z[x1] += 0.1  # y_i changes: the controller's state derivative must notice
        assert not np.array_equal(loop.rhs(t, Z)[own], base_d)


def test_controller_i_value_depends_on_y_not_on_phi_or_x_separately():
    """Same y_i from different (phi_i, x_{i,1}) pairs gives the same u_i: only y_i enters."""
    loop = loop_for("example2", "proposed")
    X = np.random.default_rng(1).normal(0, 0.5, loop.n_states)
    ctrl = loop.controllers[0]
    own = slice(loop.ctrl_offsets[0], loop.ctrl_offsets[1])
    ds1, ds2 = np.empty(4), np.empty(4)
    u1 = ctrl.rhs(0.0, 0.42, X[own], ds1)
    u2 = ctrl.rhs(5.0, 0.42, X[own], ds2)  # the law is time-invariant given y
    assert u1 == u2 and np.array_equal(ds1, ds2)


def as_matrices(b):
    n = len(b)
    A = np.zeros((n, n))
    A[:, 0] = -np.asarray(b, float)
    A[: n - 1, 1:] += np.eye(n - 1)
    return A, np.asarray(b, float)


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_observer_error_dynamics_eq5(name):
    """ds/dt = D A_s s + D B_s (x_1 - y) + Psi with s_m = (x_m - xh_m)/D^{m-1}  (4), (5)."""
    s = load_scenario(name)
    loop = loop_for(name, "proposed")
    rng = np.random.default_rng(2)
    off = loop.plant.offsets
    for _ in range(5):
        t = float(rng.uniform(0, 10))
        X = rng.normal(0, 0.5, loop.n_states)
        dX = loop.rhs(t, X)
        phi, _ = loop.plant.phi(t)
        u = loop.outputs(t, X)[0]
        psi = loop.plant.psi(t, X[: loop.plant.n_states], u)
        for i, sub in enumerate(s.subsystems):
            g = sub.controller
            n, D = g.n, g.D
            x = X[off[i] : off[i] + n]
            dx = dX[off[i] : off[i] + n]
            c0 = loop.ctrl_offsets[i]
            xh, dxh = X[c0 : c0 + n], dX[c0 : c0 + n]
            scale = D ** np.arange(n)
            s_vec = (x - xh) / scale
            ds = (dx - dxh) / scale
            A, B = as_matrices(g.b)
            y = phi[i] * x[0]
            Psi = psi[off[i] : off[i] + n] / scale
            expected = D * A @ s_vec + D * B * (x[0] - y) + Psi
            np.testing.assert_allclose(ds, expected, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("b", [(2.0, 1.0), (3.0, 3.0, 1.0), (4.0, 6.0, 4.0, 1.0)])
def test_lyapunov_equation_residual(b):
    """P_s of (6): A_s^T P + P A_s = -I, symmetric positive definite."""
    A, _ = as_matrices(b)
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(len(b)))
    assert np.abs(A.T @ P + P @ A + np.eye(len(b))).max() < 1e-10
    assert np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() > 0


def test_example2_against_independent_closed_loop():
    """Whole loop (plant, laws, init, assembly) vs a hand-written Example 2 RHS (method §5)."""
    X0 = example2_initial_state()
    loop = loop_for("example2", "proposed")
    np.testing.assert_allclose(loop.initial_state(), X0, rtol=1e-15, atol=1e-15)
    t_eval = np.linspace(0, 10, 101)
    ref = solve_ivp(
        example2_closed_loop_rhs,
        (0, 10),
        X0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-13,
        t_eval=t_eval,
    )
    res = simulate("example2", backend="reference", horizon=10.0, output_step=0.1)
    names = loop.state_names()
    for k, name in enumerate(names):
        np.testing.assert_allclose(res[name], ref.y[k], atol=2e-8, rtol=1e-7, err_msg=name)
