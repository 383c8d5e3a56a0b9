"""The compiled Rosenbrock-W integrator ROS34PW2 (sim/_fast/rosenbrock_src.py).

Agreement with the SciPy reference path at matched accuracy (the measured errors of
ROS34PW2 rtol 1e-6 against a tight run: Example 2 1.5e-6, Example 1 from t = 5 s 7e-4),
convergence under tolerance tightening, the W-method property of the coefficients, and the
failure paths of the explicit driver.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from resilient_dsc import simulate
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.sim._fast.rosenbrock import MAX_DENSE_STATES, rosenbrock_tableau

ROS = {"backend": "compiled", "method": "ROS34PW2"}


def state_names(result) -> list[str]:
    return [n for n in result.names if not n.startswith(("u", "y", "phi"))]


def max_diff(a, b, names=None) -> float:
    assert np.array_equal(a.t, b.t)
    names = a.names if names is None else names
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in names)


@pytest.fixture(scope="module")
def example2():
    return load_scenario("example2")


@pytest.fixture(scope="module")
def tight2(example2):
    """Example 2 on the reference path, DOP853 rtol 1e-11 (the oracle)."""
    return simulate(example2, backend="reference", method="DOP853", rtol=1e-11, atol=1e-13)


# ----------------------------------------------------------------------------- coefficients
def _fixed_step_error(h: float, W_kind: str, embedded: bool) -> float:
    """Forced pendulum over [0, 2] with fixed steps; W exact, zero or perturbed."""
    A, CM, m, me, a, g, gamma, _, _ = rosenbrock_tableau()
    weights = m - me if embedded else m

    def f(t, y):
        return np.array([y[1], -math.sin(y[0]) + 0.3 * math.cos(2 * t)])

    t, y = 0.0, np.array([1.0, 0.0])
    for _ in range(round(2.0 / h)):
        J = np.array([[0.0, 1.0], [-math.cos(y[0]), 0.0]])
        ft = np.array([0.0, -0.6 * math.sin(2 * t)])
        if W_kind == "zero":
            J, ft = 0 * J, 0 * ft
        elif W_kind == "perturbed":
            J, ft = J + 0.3, 0.5 * ft
        M = np.eye(2) / (h * gamma) - J
        U = np.zeros((4, 2))
        for i in range(4):
            Y = y + A[i, :i] @ U[:i]
            U[i] = np.linalg.solve(M, f(t + a[i] * h, Y) + CM[i, :i] @ U[:i] / h + g[i] * h * ft)
        y = y + weights @ U
        t += h
    # reference: the same problem with 1600 RK4 steps
    z, t, k = np.array([1.0, 0.0]), 0.0, 2.0 / 1600
    for _ in range(1600):
        k1 = f(t, z)
        k2 = f(t + k / 2, z + k / 2 * k1)
        k3 = f(t + k / 2, z + k / 2 * k2)
        k4 = f(t + k, z + k * k3)
        z, t = z + k / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + k
    return float(np.max(np.abs(y - z)))


@pytest.mark.parametrize("W_kind", ["exact", "zero", "perturbed"])
def test_order_three_for_any_jacobian_approximation(W_kind):
    """ROS34PW2 is a W-method: order 3 (embedded order 2) whatever W is."""
    for embedded, order in ((False, 3.0), (True, 2.0)):
        e = [_fixed_step_error(2.0 / k, W_kind, embedded) for k in (20, 40, 80)]
        slopes = np.log2(np.array(e[:-1]) / np.array(e[1:]))
        assert np.all(np.abs(slopes - order) < 0.2), (embedded, slopes)


# ----------------------------------------------------------------------------- agreement
def test_example2_agrees_at_matched_accuracy(example2, tight2):
    """rtol 1e-6, atol 1e-9: the same accuracy as RK45 at those tolerances (~1.6e-6)."""
    kw = {"rtol": 1e-6, "atol": 1e-9}
    ros = simulate(example2, **ROS, **kw)
    rk = simulate(example2, backend="reference", method="RK45", **kw)
    assert ros.status == "ok" and ros.stats["method"] == "ROS34PW2"
    err_ros = max_diff(ros, tight2, state_names(ros))
    err_rk = max_diff(rk, tight2, state_names(rk))
    assert err_ros < 3 * err_rk and err_ros < 5e-6
    assert max_diff(ros, tight2) < 1e-4  # u, y, phi too
    # not step-limited by the filters: far fewer steps than 20 s * 100 / 3.3 at a loose rtol
    loose = simulate(example2, **ROS, rtol=1e-4, atol=1e-7)
    assert loose.status == "ok" and loose.stats["steps"] < 400


@pytest.mark.slow
def test_example1_agrees_from_5s():
    """Example 1 after its chaotic first second: states within 1e-3, Pihat within 1%."""
    ref = simulate("example1", backend="reference")
    ros = simulate("example1", **ROS, rtol=1e-7, atol=1e-10)
    assert ros.status == ref.status == "ok"
    late = ros.t >= 5.0
    for n in state_names(ros):
        if n.startswith("x") and not n.startswith("xhat"):
            assert np.max(np.abs(ros[n][late] - ref[n][late])) < 1e-3, n
    for i in (1, 2):
        a, b = ros[f"Pihat{i}"][late], ref[f"Pihat{i}"][late]
        assert np.max(np.abs(a - b) / np.abs(b)) < 0.01


def test_error_shrinks_with_the_tolerance(example2, tight2):
    errs = []
    for rtol in (1e-4, 1e-6, 1e-8):
        r = simulate(example2, **ROS, rtol=rtol, atol=rtol * 1e-3)
        errs.append(max_diff(r, tight2, state_names(r)))
    assert errs[0] > 10 * errs[1] > 100 * errs[2]
    assert errs[2] < 1e-7


def test_very_stiff_filters_take_few_steps(example2):
    """1/kappa = 1000: RK45 needs > 6,000 steps for stability, ROS34PW2 is accuracy-bound."""
    sc = example2.with_gains(
        [
            replace(s.controller, kappa=(1e-3,) * len(s.controller.kappa))
            for s in example2.subsystems
        ]
    )
    kw = {"rtol": 1e-6, "atol": 1e-9, "horizon": 10.0}
    ros = simulate(sc, **ROS, **kw)
    rk = simulate(sc, backend="compiled", method="RK45", **kw)
    assert ros.status == rk.status == "ok"
    assert ros.stats["nfev"] < rk.stats["nfev"] / 2
    assert max_diff(ros, rk, state_names(ros)) < 1e-4


# ----------------------------------------------------------------------------- random scenarios
def random_scenario(N, orders, params):
    """psi_{i,j} = p sin(x_{i,j}) + r x_{i,j} + q x_{l,1} (l the next subsystem), safe
    phi = 1 + a sin(w t + c) >= 0.6; one expression shape for every N and n_i (one module)."""
    subs = []
    for i in range(1, N + 1):
        n = orders[i - 1]
        p, r, q, a, w, c, D, alpha = params[i - 1]
        l = i % N + 1
        psi = [f"{p}*sin(x{i}_{j}) + {r}*x{i}_{j} + {q}*x{l}_1" for j in range(1, n + 1)]
        ctrl = {
            "type": "proposed",
            "D": D,
            "b": [float(math.comb(n, j)) for j in range(1, n + 1)],
            "alpha": [alpha] * n,
            "kappa": 0.01,
            "delta": 1.0,
            "rho": 20.0,
            "sigma": 1e-5,
            "k": [abs(p) + abs(r) + abs(q)] * n,
        }
        subs.append(
            {
                "x0": [0.3 * (-1) ** i] + [0.1] * (n - 1),
                "sensitivity": f"1 + {a}*sin({w}*t + {c})",
                "psi": psi,
                "controller": ctrl,
            }
        )
    return scenario_from_dict({"name": "random-stiff", "subsystems": subs, "horizon": 2.0})


subsystem_params = st.tuples(
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.floats(-0.3, 0.3),
    st.floats(0.0, 0.4),
    st.floats(0.5, 5.0),
    st.floats(0.0, 3.0),
    st.floats(1.0, 3.0),
    st.floats(1.0, 5.0),
).map(lambda t: tuple(round(v, 3) for v in t))


@st.composite
def scenarios(draw):
    N = draw(st.integers(2, 3))
    orders = draw(st.lists(st.integers(2, 4), min_size=N, max_size=N))
    params = draw(st.lists(subsystem_params, min_size=N, max_size=N))
    return random_scenario(N, orders, params)


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_random_smooth_scenarios_agree(sc):
    ref = simulate(sc, backend="reference", method="DOP853", rtol=1e-10, atol=1e-12)
    ros = simulate(sc, **ROS, rtol=1e-8, atol=1e-11)
    assert ros.status == ref.status
    if ref.ok:  # u_i reaches hundreds for n_i = 4: relative to each signal's size
        for n in ref.names:
            scale = 1.0 + float(np.max(np.abs(ref[n])))
            assert np.max(np.abs(ros[n] - ref[n])) < 1e-5 * scale, n


# ----------------------------------------------------------------------------- failure paths
def test_divergence_is_named_with_partial_trajectory(example2):
    kw = {"horizon": 5.0, "divergence_bound": 5.0, "rtol": 1e-8, "atol": 1e-11}
    ref = simulate(example2, backend="reference", **kw)
    ros = simulate(example2, **ROS, **kw)
    assert ref.status == ros.status == "diverged"
    assert ros.failure["signal"] == ref.failure["signal"]
    assert ros.failure["subsystem"] == ref.failure["subsystem"]
    # the bound is crossed inside a step: the first accepted step beyond it
    assert ros.failure["time"] == pytest.approx(ref.failure["time"], abs=0.05)
    assert abs(ros.failure["value"]) > 5.0
    assert ros.t[-1] == pytest.approx(ros.failure["time"])
    assert f"subsystem {ref.failure['subsystem']}, signal {ref.failure['signal']}" in ros.message
    assert "exceeded the divergence bound 5" in ros.message


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_overflow_ends_as_nonfinite(example2):
    subs = tuple(
        s.__class__(
            s.model.__class__(
                tuple(1e200 * v for v in s.model.x0), s.model.psi, s.model.sensitivity
            ),
            s.controller,
        )
        for s in example2.subsystems
    )
    ros = simulate(example2.replace(subsystems=subs), **ROS, horizon=1.0, divergence_bound=1e308)
    assert ros.status == "nonfinite"
    assert ros.failure["time"] == 0.0 and ros.failure["signal"].startswith("Pihat")
    assert ros.t.size == 1


def test_max_nfev_budget_counts_the_jacobian(example2):
    ros = simulate(example2, **ROS, max_nfev=300)
    assert ros.status == "failed"
    assert "max_nfev = 300" in ros.message
    assert ros.stats["nfev"] > 300


def test_split_run_is_identical_to_one_call(example2):
    """The carry keeps the Jacobian and its age: progress pieces take the same steps."""
    kw = {"rtol": 1e-6, "atol": 1e-9, "horizon": 5.0}
    calls = []
    whole = simulate(example2, **ROS, **kw)
    split = simulate(example2, **ROS, **kw, progress=lambda t, T, n: calls.append(t))
    assert len(calls) > 1
    assert split.stats["nfev"] == whole.stats["nfev"]
    assert split.stats["steps"] == whole.stats["steps"]
    assert max_diff(split, whole) == 0.0


def test_large_loop_is_refused():
    sc = load_scenario(f"ring:{MAX_DENSE_STATES // 6 + 1}")  # 6 states per pendulum
    with pytest.raises(InputError, match="dense"):
        simulate(sc, **ROS, horizon=0.1)


def test_reference_path_refuses_the_compiled_only_method(example2):
    with pytest.raises(InputError, match="compiled backend only"):
        simulate(example2, backend="reference", method="ROS34PW2", horizon=0.1)
