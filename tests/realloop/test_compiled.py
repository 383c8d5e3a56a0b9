"""The real loop on the compiled engine against the reference real loop (short horizons)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from resilient_dsc import simulate  # noqa: E402
from resilient_dsc.scenarios.schema import scenario_from_dict  # noqa: E402

from .helpers import linear_chain, scenario_with  # noqa: E402


def _pair(scenario, **kw):
    ref = simulate(scenario, backend="reference", **kw)
    fast = simulate(scenario, backend="compiled", **kw)
    assert fast.stats["backend"] == "compiled"
    return ref, fast


def _max_diff(a, b) -> float:
    assert set(a.signals) == set(b.signals)
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    return max(float(np.abs(a.signals[k] - b.signals[k]).max()) for k in a.signals)


def test_continuous_saturation_agrees():
    ref, fast = _pair("example2", horizon=0.5, u_max=5.0, rtol=1e-10, atol=1e-12)
    assert ref.ok and fast.ok
    assert np.abs(fast["u1"]).max() == pytest.approx(5.0)
    assert _max_diff(ref, fast) < 1e-6  # ucmd reaches ~30: 1e-7 relative to rounding of kinks


def test_sampled_zoh_agrees():
    ref, fast = _pair("example2", horizon=0.3, sample_period=0.002, u_max=20.0)
    assert ref.ok and fast.ok
    assert _max_diff(ref, fast) < 1e-9


@pytest.mark.parametrize("kind", ["white", "colored"])
def test_sampled_quantum_and_noise_agree(kind):
    noise = {"std": 1e-3, "seed": 4, "kind": kind}
    if kind == "colored":
        noise["tau"] = 0.02
    ref, fast = _pair("example2", horizon=0.3, sample_period=0.002, quantum=1e-3, noise=noise)
    assert ref.ok and fast.ok
    assert np.array_equal(ref["ymeas1"], fast["ymeas1"])  # same samples, same quantiser
    assert _max_diff(ref, fast) < 1e-9


FAULTS = {
    "step": {"type": "step", "time": 0.1, "value": 0.5},
    "step_width": {"type": "step", "time": 0.1, "value": 0.5, "width": 0.05},
    "ramp": {"type": "ramp", "time": 0.05, "rate": 2.0, "floor": 0.6},
    "dropout": {"type": "dropout", "time": 0.05, "period": 0.1, "duration": 0.03, "floor": 0.2},
}


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_faults_sampled_agree(name):
    sc = scenario_with("example2", sub1={"fault": FAULTS[name]}, sample_period=0.002)
    ref, fast = _pair(sc, horizon=0.3)
    assert ref.ok and fast.ok
    assert _max_diff(ref, fast) < 1e-9
    assert fast["phi1"].min() < ref["phi1"].max()  # the fault acted


@pytest.mark.slow  # each fault shape is a new compiled module (minutes on a busy machine)
@pytest.mark.parametrize("name", ["step_width", "ramp", "dropout"])
def test_faults_continuous_agree(name):
    # edges off the 0.01 s output grid: at an edge itself the two paths may sit on either side
    # of the jump (the expression's t - (t0 + k P + d) and fmod round differently)
    fault = dict(FAULTS[name], time=FAULTS[name]["time"] + 5e-4)
    sc = scenario_with("example2", sub1={"fault": fault})
    ref, fast = _pair(sc, horizon=0.3, rtol=1e-9, atol=1e-11)
    assert ref.ok and fast.ok
    names = [k for k in ref.signals if k.startswith(("x", "phi", "y"))]
    assert max(np.abs(ref[k] - fast[k]).max() for k in names) < 1e-5


def test_example1_short_horizon_with_u_max():
    ref, fast = _pair("example1", horizon=0.3, u_max=50.0)
    assert ref.ok and fast.ok
    for k in ("x1_1", "x1_2", "x2_1", "x2_2"):
        assert np.abs(ref[k] - fast[k]).max() < 1e-4


def test_divergence_message_on_compiled_path():
    r = simulate(
        "example1", horizon=3.0, sample_period=0.01, divergence_bound=1e3, backend="compiled"
    )
    assert r.status == "diverged"
    assert r.failure["subsystem"] in (1, 2)
    assert r.message.startswith("diverged: subsystem ")
    assert "at t = " in r.message
    assert r.t[-1] == pytest.approx(r.failure["time"])


def test_exact_double_integrator_on_compiled_path():
    Ts = 0.01
    sc = scenario_from_dict(linear_chain(2.0), source="chain")
    ref = simulate(sc, sample_period=Ts, output_step=Ts, backend="reference")
    fast = simulate(sc, sample_period=Ts, output_step=Ts, backend="compiled")
    assert fast.ok
    # the reference matches expm + the RK4 polynomial to 1e-10 (test_sampled); so does this
    assert _max_diff(ref, fast) < 1e-11


def test_auto_backend_note_for_unsupported_method():
    r = simulate("example2", horizon=0.05, sample_period=0.005, method="Radau")
    assert "backend_note" in r.info and "Radau" in r.info["backend_note"]


def test_a_stiff_crawl_while_diverging_reads_diverged(monkeypatch):
    """Example 1 with u_max = 50 turns stiff as it diverges: the run ends at the default RHS
    budget (lowered here) with the growth that makes it a divergence, and the stiff mode."""
    from resilient_dsc.realloop import compiled

    monkeypatch.setattr(compiled, "DEVICE_MAX_NFEV", 1_500_000)
    r = simulate("example1", horizon=4.0, u_max=50.0, backend="compiled", rtol=1e-8, atol=1e-10)
    assert r.status == "diverged", r.message
    assert r.message.startswith("diverged: subsystem 1, signal ")
    assert "grew" in r.message and "-fold since t = " in r.message
    assert "the loop became stiff" in r.message and "budget of 2e+06 calls" in r.message
    assert 2.0 < r.t[-1] < 3.0  # the last row is the state where it stopped


def test_stall_verdict_needs_growth():
    """The criterion alone: the same stalled state reads "diverged" only when the largest state
    grew GROWTH_FACTOR-fold within GROWTH_WINDOW seconds (else "failed")."""
    from resilient_dsc.realloop import compiled
    from resilient_dsc.scenarios import load_scenario
    from resilient_dsc.sim.closed_loop import ClosedLoop
    from resilient_dsc.sim.simulate import make_controller, resolve_gains

    sc = load_scenario("example1")
    gains = resolve_gains(sc, None)
    loop = ClosedLoop(sc.plant, [make_controller(g) for g in gains])
    prep = compiled._prepared(sc.plant, gains, np.full(sc.N, 50.0))
    mod = prep.plant.module
    Y = mod.initial_state(prep.S, prep.x0, 0.0)
    Y[0] = 5e3
    T = np.array([0.0, 1.0, 2.0])
    flat = np.tile(Y, (3, 1))
    status, failure = compiled._stall_failure(loop, prep, mod, Y, (2.5, 1e-8, 1e9), 20.0, T, flat)
    assert status == "failed" and "the integrator stalled" in failure["cause"]
    small = flat / 100.0
    status, failure = compiled._stall_failure(loop, prep, mod, Y, (2.5, 1e-8, 1e9), 20.0, T, small)
    assert status == "diverged" and failure["index"] == 0 and failure["value"] == 5e3
    assert "grew 100-fold since t = 1 s" in failure["cause"]
