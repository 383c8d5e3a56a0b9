"""simulate_batch (sim/batch.py): compiled prange batches against one-by-one reference runs."""

from __future__ import annotations

import math

import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.sim.batch import VARIATION_KEYS, apply_variation, simulate_batch

VARIATIONS = [
    {},
    {"x0_scale": 1.3},
    {"gains": {"rho": 20.0, "alpha": [5.0, 2.0]}},
    {"phi_amplitude": [0.5, 1.0, 0.8]},
    {"x0": [[0.1, 0.0], [0.2, 0.0], [-0.3, 0.1]], "gains": [None, {"D": 2.5}, {}]},
]
KEYS = ("ultimate_bound", "iae_x1", "max_abs_u", "final_Pihat")


@pytest.fixture(scope="module")
def example2():
    return load_scenario("example2")


@pytest.fixture(scope="module")
def pair(example2):
    kw = {"horizon": 6.0}
    return (
        simulate_batch(example2, VARIATIONS, **kw),
        simulate_batch(example2, VARIATIONS, backend="reference", **kw),
    )


def test_compiled_batch_metrics_match_reference_runs(pair):
    fast, ref = pair
    assert [r["run"] for r in fast] == list(range(len(VARIATIONS)))
    for a, b in zip(fast, ref, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert a["message"] == b["message"]
        for sa, sb in zip(a["subsystems"], b["subsystems"], strict=True):
            assert sa.keys() == sb.keys()
            assert sa["controller"] == sb["controller"] == "proposed"
            for key in KEYS:
                assert sa[key] == pytest.approx(sb[key], rel=1e-6, abs=1e-9), key
            if sb["settling_time"] is None:
                assert sa["settling_time"] is None
            else:
                assert sa["settling_time"] == pytest.approx(sb["settling_time"], abs=0.011)
        assert a["stats"]["nfev"] == b["stats"]["nfev"]


def test_variations_change_the_runs(pair):
    fast, _ = pair
    base = fast[0]["subsystems"][0]["iae_x1"]
    assert fast[1]["subsystems"][0]["iae_x1"] > base  # larger initial state
    assert fast[2]["subsystems"][0]["final_Pihat"] != fast[0]["subsystems"][0]["final_Pihat"]


def test_apply_variation_builds_the_scenario(example2):
    sc = apply_variation(example2, {"x0_scale": 2.0, "gains": {"rho": 10.0}, "phi_amplitude": 0.0})
    assert sc.subsystems[0].model.x0 == (1.4, 0.0)
    assert all(s.controller.rho == 10.0 for s in sc.subsystems)
    phi, _ = sc.plant.phi(0.7)
    assert phi.tolist() == [1.0, 1.0, 1.0]  # amplitude 0: ideal sensors


def test_diverging_variation_reports_subsystem_and_signal(example2):
    out = simulate_batch(example2, [{"x0_scale": 3.0}], horizon=2.0, divergence_bound=5.0)[0]
    assert out["status"] == "diverged"
    f = out["failure"]
    assert f["subsystem"] in (1, 2, 3) and f["signal"]
    assert abs(f["value"]) > 5.0
    assert out["message"].startswith(f"diverged: subsystem {f['subsystem']}, signal ")
    assert all(s["settling_time"] is None for s in out["subsystems"])


def test_trajectories_on_request_and_one_worker(example2):
    out = simulate_batch(example2, [{"x0_scale": 0.5}], horizon=1.0, return_trajectories=True)
    res = out[0]["result"]
    assert res.t[-1] == 1.0 and res.ok
    one = simulate_batch(example2, [{"x0_scale": 0.5}], horizon=1.0, workers=1)[0]
    assert one["subsystems"][0]["iae_x1"] == pytest.approx(
        out[0]["subsystems"][0]["iae_x1"], rel=1e-9
    )


@pytest.mark.parametrize(
    ("variation", "match"),
    [
        ({"x0_scal": 1.0}, r"variations\[0\]: x0_scal: unknown variation key"),
        ({"x0": [[1.0, 0.0]]}, r"variations\[0\]: x0: expected 3 lists"),
        ({"x0": [[1.0], [0, 0], [0, 0]]}, r"x0\[1\]: subsystem 1 has 2 states"),
        ({"x0_scale": "big"}, "x0_scale: expected a finite number"),
        ({"gains": {"b": [1.0, -1.0]}}, r"gains\[1\]\.b: value 2 must be > 0"),
        ({"gains": {"bogus": 1}}, r"gains\[1\]\.bogus: unknown field"),
        ({"phi_amplitude": [1.0, 2.0]}, "phi_amplitude: expected one entry per subsystem"),
    ],
)
def test_bad_variations_name_the_field(example2, variation, match):
    with pytest.raises(InputError, match=match):
        simulate_batch(example2, [variation], horizon=0.1)


def test_variation_keys_documented():
    import resilient_dsc.sim.batch as batch

    for key in VARIATION_KEYS:
        assert f"``{key}``" in batch.__doc__
    assert math.isfinite(len(VARIATION_KEYS))


def test_batch_run_takes_the_steps_of_simulate():
    """With no method named, a batch run is the run ``simulate`` makes: same method (the
    automatic choice), same steps, same right-hand-side calls."""
    from resilient_dsc import simulate

    kw = {"horizon": 4.0, "rtol": 1e-6, "atol": 1e-9}
    alone = simulate("example2", **kw)
    (run,) = simulate_batch("example2", [{}], **kw)
    assert run["stats"]["method"] in alone.stats["choice"]
    assert run["stats"]["choice"].startswith(f"auto: {run['stats']['method']}")
    assert run["stats"]["nfev"] == alone.stats["nfev"]
    named = simulate_batch("example2", [{}], method="DOP853", **kw)[0]
    assert named["stats"]["choice"] == "as given" and named["stats"]["nfev"] != run["stats"]["nfev"]


def test_warm_engine_runs_its_jobs_and_refuses_unknown_ones():
    from resilient_dsc.warm import DEFAULT_JOBS, WARM_JOBS, warm_engine

    said = []
    out = warm_engine(["sampled"], processes=1, progress=said.append)
    assert list(out) == ["sampled"] and out["sampled"] > 0
    assert said == [f"engine: sampled ready in {out['sampled']:.1f} s"]
    with pytest.raises(ValueError, match="unknown warm-up job"):
        warm_engine(["nope"])
    assert {"explicit", "multistep", "sampled", "stiff", "parallel"} <= set(WARM_JOBS)
    assert set(DEFAULT_JOBS) == set(WARM_JOBS) - {"parallel"}  # the twins: large loops only


def test_warm_engine_from_a_script_without_a_main_guard_says_what_to_do(tmp_path):
    """Its processes are spawned and import the script again: without the main guard each
    one dies at start, and the message says to add the guard (not a bare BrokenProcessPool)."""
    import subprocess
    import sys

    script = tmp_path / "warm.py"
    script.write_text('from resilient_dsc import warm_engine\nwarm_engine(["sampled"], 1)\n')
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("RuntimeError: warm_engine: a warm-up process died (jobs done: none)")
    assert 'if __name__ == "__main__":' in last


def test_large_batch_takes_the_multistep_method_where_it_needs_fewer_calls():
    """A large batch with no method named measures LSODA against the automatic choice on a few
    of its own runs and takes it where it needs fewer RHS calls on each (Example 2: a third);
    on Example 1, where it needs more, the explicit pair stays."""
    from resilient_dsc.sim.batch import PROBE_MIN_RUNS

    kw = {"horizon": 4.0, "rtol": 1e-6, "atol": 1e-9}
    variations = [{"x0_scale": 0.9 + 0.01 * k} for k in range(PROBE_MIN_RUNS)]
    runs = simulate_batch("example2", variations, **kw)
    rk = simulate_batch("example2", variations[:1], method="RK45", **kw)[0]
    assert {r["stats"]["method"] for r in runs} == {"LSODA"}
    assert "fewer RHS calls than RK45" in runs[0]["stats"]["choice"]
    assert all(r["status"] == "ok" for r in runs)
    assert runs[0]["stats"]["nfev"] < 0.6 * rk["stats"]["nfev"]
    ub = [s["ultimate_bound"] for s in runs[0]["subsystems"]]
    assert ub == pytest.approx([s["ultimate_bound"] for s in rk["subsystems"]], rel=1e-3, abs=1e-6)
    kept = simulate_batch("example1", [{}] * PROBE_MIN_RUNS, horizon=2.0, rtol=1e-6, atol=1e-9)
    assert kept[0]["stats"]["method"] == "RK45"
    assert "LSODA measured on 4 runs of the batch" in kept[0]["stats"]["choice"]


def test_scheduling_and_shared_gains_leave_every_run_unchanged(example2):
    """Runs handed to the threads one at a time, gains shared by several runs (validated
    once): every run equals the same run alone on one thread, bit for bit, in order."""
    slow = {"kappa": [0.002], "rho": 150.0}  # stiff filters: a slow run among fast ones
    fast = {"D": 3.0}
    variations = [
        {"x0_scale": 0.6 + 0.1 * k, "gains": slow if k % 3 == 0 else fast} for k in range(7)
    ]
    variations.append({"x0_scale": 1.1, "gains": dict(fast)})  # equal, not the same object
    kw = {"horizon": 2.0, "method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    together = simulate_batch(example2, variations, workers=2, **kw)
    for k, var in enumerate(variations):
        alone = simulate_batch(example2, [var], workers=1, **kw)[0]
        assert together[k] == {**alone, "run": k}
    assert together[0]["stats"]["nfev"] > together[1]["stats"]["nfev"]  # the slow ones are
    with_progress = simulate_batch(example2, variations, progress=True, **kw)
    assert with_progress == together


def test_a_bad_gains_object_shared_by_runs_names_its_first_run(example2):
    bad = {"b": [1.0, -1.0]}
    variations = [{}, {"gains": bad}, {"gains": bad}]
    with pytest.raises(InputError, match=r"variations\[1\]: gains\[1\]\.b: value 2 must be > 0"):
        simulate_batch(example2, variations, horizon=0.1)


def test_a_batch_reports_progress_and_refuses_a_bad_thread_count(example2, capsys):
    kw = {"horizon": 0.5, "method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    variations = [{"x0_scale": 0.6 + 0.1 * k} for k in range(3)]
    simulate_batch(example2, variations, workers=2, progress=True, **kw)
    assert "batch: 3/3 runs" in capsys.readouterr().err
    with pytest.raises(ValueError, match="workers must be in 1.."):
        simulate_batch(example2, variations, workers=10_000, **kw)
