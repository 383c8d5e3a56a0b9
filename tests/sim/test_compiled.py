"""Compiled path (sim/compiled.py) against the SciPy reference path.

Agreement contract (issue 4): Example 2 and random smooth scenarios within 1e-6 on every signal
at the default tolerances; Example 1 from t = 5 s within 1e-3 on the states and 1% on Pihat
(slow at the default tolerances; at RK45 rtol 1e-6 in the default suite). The compiled code is
cached on disk (``$RESILIENT_DSC_CACHE``), so only the first run on a machine compiles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from resilient_dsc import simulate
from resilient_dsc.control import DominationGains
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.sim._fast import codegen
from resilient_dsc.sim._fast.modules import cache_dir, module_source
from resilient_dsc.sim.simulate import resolve_gains

SIGNAL_TOL = 1e-6


def max_diff(a, b) -> float:
    assert a.names == b.names
    assert np.array_equal(a.t, b.t)
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in a.names)


def with_domination(scenario, L=3.0):
    return scenario.with_gains([DominationGains(n=n, L=L) for n in scenario.orders])


@pytest.fixture(scope="module")
def example2():
    return load_scenario("example2")


def test_example2_proposed_agrees_at_default_tolerances(example2):
    ref = simulate(example2)
    fast = simulate(example2, backend="compiled")
    assert fast.status == ref.status == "ok"
    assert max_diff(fast, ref) < SIGNAL_TOL
    # same algorithm, same step sequence
    assert fast.stats["nfev"] == ref.stats["nfev"]
    assert fast.stats["steps"] == ref.stats["steps"]
    assert fast.stats["backend"] == "compiled"
    assert fast.stats["wall_s"] > 0


@pytest.mark.parametrize("controller", ["nonadaptive", "domination"])
def test_example2_other_controllers_agree(example2, controller):
    sc = with_domination(example2) if controller == "domination" else example2
    kw = {} if controller == "domination" else {"controller": controller}
    ref = simulate(sc, horizon=5.0, **kw)
    fast = simulate(sc, horizon=5.0, backend="compiled", **kw)
    assert fast.controllers == ref.controllers
    assert fast.controllers[0] == controller
    assert max_diff(fast, ref) < SIGNAL_TOL


def test_example2_rk45_same_steps_as_scipy(example2):
    ref = simulate(example2, method="RK45", rtol=1e-6, atol=1e-9)
    fast = simulate(example2, method="RK45", rtol=1e-6, atol=1e-9, backend="compiled")
    assert fast.stats["nfev"] == ref.stats["nfev"]
    assert max_diff(fast, ref) < 1e-9


def test_divergence_is_detected_with_partial_trajectory(example2):
    kw = {"horizon": 5.0, "divergence_bound": 5.0}
    ref = simulate(example2, **kw)
    fast = simulate(example2, backend="compiled", **kw)
    assert ref.status == fast.status == "diverged"
    assert fast.failure["signal"] == ref.failure["signal"]
    # step sizes differ in the last digits (error estimates summed in another order)
    assert fast.failure["time"] == pytest.approx(ref.failure["time"], rel=1e-6)
    assert abs(fast.failure["value"]) > 5.0
    assert fast.t.size == ref.t.size and fast.t[-1] == pytest.approx(fast.failure["time"])
    assert "exceeded the divergence bound 5" in fast.message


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
    fast = simulate(
        example2.replace(subsystems=subs), backend="compiled", horizon=1.0, divergence_bound=1e308
    )
    # y^2 = inf in the adaptation law (26) at the first right-hand side evaluation
    assert fast.status == "nonfinite"
    assert fast.failure["time"] == 0.0 and fast.failure["signal"].startswith("Pihat")
    assert "NaN or infinite" in fast.message
    assert fast.t.size == 1


def test_max_nfev_budget(example2):
    fast = simulate(example2, backend="compiled", max_nfev=500)
    assert fast.status == "failed"
    assert "max_nfev = 500" in fast.message
    assert fast.stats["nfev"] > 500


def test_implicit_method_is_refused(example2):
    with pytest.raises(InputError, match="compiled backend runs RK23, RK45, DOP853"):
        simulate(example2, backend="compiled", method="Radau")


def test_example1_rk45_states_and_pihat():
    """Example 1 at the baseline script's settings (RK45 rtol 1e-6) on both paths."""
    kw = {"method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    ref = simulate("example1", **kw)
    fast = simulate("example1", backend="compiled", **kw)
    _check_example1(fast, ref)


@pytest.mark.slow
def test_example1_default_tolerances():
    ref = simulate("example1")
    fast = simulate("example1", backend="compiled")
    _check_example1(fast, ref)


def _check_example1(fast, ref):
    assert fast.status == ref.status == "ok"
    late = fast.t >= 5.0
    for n in fast.names:
        if n.startswith("x") and not n.startswith("xhat"):
            assert np.max(np.abs(fast[n][late] - ref[n][late])) < 1e-3, n
    for i in (1, 2):
        a, b = fast[f"Pihat{i}"][late], ref[f"Pihat{i}"][late]
        assert np.max(np.abs(a - b) / np.abs(b)) < 0.01


# ----------------------------------------------------------------------------- random scenarios
def random_scenario(N, orders, params, controller):
    """psi_{i,j} = p sin(x_{i,j}) + q x_{l,1} (l the next subsystem), phi = 1 + a sin(w t + c).

    A2 holds with k_{i,j} = |p| + |q|; b from (s + 1)^n (Hurwitz). One expression shape for
    every N and n_i, so all examples share one compiled module.
    """
    subs = []
    for i in range(1, N + 1):
        n = orders[i - 1]
        p, q, a, w, c, D, alpha, rho = params[i - 1]
        l = i % N + 1
        psi = [f"{p}*sin(x{i}_{j}) + {q}*x{l}_1" for j in range(1, n + 1)]
        ctrl = {
            "type": controller if controller != "domination" else "proposed",
            "D": D,
            "b": [float(math.comb(n, j)) for j in range(1, n + 1)],
            "alpha": [alpha] * n,
            "kappa": 0.02,
            "delta": 1.0,
            "rho": rho,
            "sigma": 1e-5,
            "k": [abs(p) + abs(q)] * n,
        }
        subs.append(
            {
                "x0": [0.3 * (-1) ** i] + [0.1] * (n - 1),
                "sensitivity": f"1 + {a}*sin({w}*t + {c})",
                "psi": psi,
                "controller": ctrl,
            }
        )
    sc = scenario_from_dict({"name": "random", "subsystems": subs, "horizon": 2.0})
    return with_domination(sc) if controller == "domination" else sc


subsystem_params = st.tuples(
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.floats(0.0, 0.4),
    st.floats(0.5, 5.0),
    st.floats(0.0, 3.0),
    st.floats(1.0, 3.0),
    st.floats(1.0, 5.0),
    st.floats(5.0, 50.0),
).map(lambda t: tuple(round(v, 3) for v in t))


@st.composite
def scenarios(draw):
    N = draw(st.integers(2, 3))
    orders = draw(st.lists(st.integers(2, 4), min_size=N, max_size=N))
    params = draw(st.lists(subsystem_params, min_size=N, max_size=N))
    controller = draw(st.sampled_from(["proposed", "nonadaptive", "domination"]))
    return random_scenario(N, orders, params, controller)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_random_smooth_scenarios_agree(sc):
    ref = simulate(sc)
    fast = simulate(sc, backend="compiled")
    assert fast.status == ref.status
    if ref.ok:
        assert max_diff(fast, ref) < SIGNAL_TOL


# ----------------------------------------------------------------------------- code generation
def test_generated_source_contains_only_emitted_code(example2):
    psi = codegen.psi_groups(example2.plant)
    phi = codegen.phi_groups(example2.plant)
    src = codegen.plant_source(psi, phi)
    assert "eval" not in src and "exec" not in src
    # (g/l_m) folded to one parameter with the reference path's own arithmetic
    coupled = [g for g in psi if g.n_foreign == 1]
    assert coupled[0].floats[0][0] == 9.8 / 9.0
    # three different sensitivities -> three phi shapes, psi_{i,1} = 0 shared by all
    assert len(phi) == 3
    assert any(len(g.ints) == 3 and g.floats == [[0.0]] * 3 for g in psi)


def test_module_is_keyed_by_source_and_cached(example2, tmp_path, monkeypatch):
    monkeypatch.setenv("RESILIENT_DSC_CACHE", str(tmp_path))
    assert cache_dir() == tmp_path / "compiled"
    src = module_source(
        codegen.plant_source(codegen.psi_groups(example2.plant), codegen.phi_groups(example2.plant))
    )
    other = module_source(
        codegen.plant_source(
            codegen.psi_groups(load_scenario("example1").plant),
            codegen.phi_groups(load_scenario("example1").plant),
        )
    )
    assert src != other
    assert "laws.py + jitlaws.py" in src


def test_resolve_then_compile_uses_the_law_functions():
    from resilient_dsc.control import laws
    from resilient_dsc.sim._fast import jitlaws

    assert jitlaws.dsc_rhs.py_func.__code__ is laws.dsc_rhs.__code__
    assert jitlaws.domination_rhs.py_func.__code__ is laws.domination_rhs.__code__
    sc = load_scenario("example2")
    assert len(resolve_gains(sc, None)) == 3
