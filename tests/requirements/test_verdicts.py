"""Every verdict asks the requirement: falsify's measure is minus the robustness, tune's
constraint and held-out verdict use the same formula, a sweep's run is stable iff it holds;
each checked against an independent run of the formula on the trajectory."""

from __future__ import annotations

import math

import pytest

from resilient_dsc import load_scenario, simulate
from resilient_dsc.errors import InputError
from resilient_dsc.falsification import falsify
from resilient_dsc.falsification.spec import falsify_spec_from_dict
from resilient_dsc.tuning.objective import constraints
from resilient_dsc.tuning.verdict import failures

pytest.importorskip("optuna")

#: settles within 4 s and stays (not a batch-metric fragment: needs the trajectories)
SETTLE = "eventually[0:4](always(abs(x1_1) < 0.05 and abs(x2_1) < 0.05 and abs(x3_1) < 0.05))"
TUNE = """\
scenario = "example2"
controller = "{controller}"
horizon = 8.0
trials = 2
batch = 2
seed = 1
rtol = 1e-6
atol = 1e-9
[free]
{free}
[uncertainty]
samples = 2
phi_amplitude = {{uniform = [0.0, 0.6]}}
phi_frequency = {{loguniform = [0.5, 20.0]}}
phi_phase = {{uniform = [0.0, 6.283185307179586]}}
x0_scale = {{uniform = [0.5, 1.5]}}
[objective]
minimize = {{max_abs_u = 1.0, iae_x1 = 10.0}}
[constraints]
stl = "{stl}"
[validation]
samples = 4
seed = 1000
suggest = false
rtol = 1e-6
atol = 1e-9
"""
FREE = "D = {low = 1.0, high = 10.0, log = true}\nrho = {low = 0.1, high = 200.0, log = true}"
BOX = {
    "phi_amplitude": {"uniform": [0.0, 0.9]},
    "phi_frequency": {"loguniform": [0.2, 20.0]},
    "x0_scale": {"uniform": [0.5, 1.5]},
}


def test_falsify_measure_is_minus_the_robustness(tmp_path):
    spec = {
        "scenario": "example2",
        "horizon": 8.0,
        "trials": 4,
        "batch": 2,
        "sampler": "random",
        "rtol": 1e-6,
        "atol": 1e-9,
        "uncertainty": BOX,
        "violation": {"stl": SETTLE},
    }
    res = falsify(spec, out=tmp_path / "f", progress=False, plots=False)
    hist = res.report["history"]
    assert len(hist) == 4 and res.report["margin_units"] == "robustness"
    w = res.worst
    rho = w["metrics"]["robustness"]
    assert w["violation"] == pytest.approx(-rho) and res.margin == pytest.approx(rho)
    assert (
        res.violated == any(h["violated"] for h in hist) == (min(-h["violation"] for h in hist) < 0)
    )
    # independently: worst.toml through simulate, the formula evaluated on its trajectory
    again = simulate(load_scenario(res.worst_path), requirement=SETTLE)
    assert again.info["requirement"]["robustness"] == pytest.approx(rho, rel=1e-2, abs=1e-4)
    assert res.report["reproduced"]["agrees"] is True
    assert SETTLE in (tmp_path / "f" / "report.md").read_text()


def test_falsify_spec_errors_name_the_field():
    base = {"scenario": "example2", "uncertainty": BOX}
    with pytest.raises(InputError, match=r"violation\.stl: expected '\)'.*column"):
        falsify_spec_from_dict({**base, "violation": {"stl": "always(x1_1 < 1"}})
    with pytest.raises(InputError, match="or an STL formula, stl"):
        falsify_spec_from_dict({**base, "violation": {}})
    # without a formula the spec (and its fingerprint) is what it was
    a = falsify_spec_from_dict({**base, "violation": {"stable_bound": 0.1}})
    assert a.violation.stl is None and a.violation.requirement(3) is None


def test_constraint_and_verdict_of_rows():
    rows = [
        {"status": "stable", "robustness": 0.2},
        {"status": "unstable", "robustness": -0.1},
    ]
    assert failures(rows, None, None) == 1
    from resilient_dsc.tuning.spec import tune_spec_from_dict  # noqa: F401  (spec parses stl)

    class S:  # constraints() reads nothing else of the spec with a formula
        pass

    assert constraints(rows, S()) == [pytest.approx(0.1)]
    assert constraints(rows[:1], S()) == [pytest.approx(-0.2)]
    unfinished = [*rows, {"status": "diverged", "robustness": -math.inf}]
    assert constraints(unfinished, S()) == [1.0] and failures(unfinished, None, None) == 2


def test_tune_with_an_stl_constraint_and_its_held_out_verdict(tmp_path):
    from resilient_dsc.sim.batch import apply_variation
    from resilient_dsc.tuning import load_tune_spec, tune
    from resilient_dsc.tuning.training import validation_draws, variation

    path = tmp_path / "tiny.toml"
    path.write_text(TUNE.format(controller="proposed", free=FREE, stl=SETTLE))
    spec = load_tune_spec(path)
    assert spec.stl == SETTLE and spec.stable_bound is None
    res = tune(path, out=tmp_path / "t", progress=False, plots=False)
    v = res.report["verdict"]
    assert v["runs"] == 4
    # independently: the tuned gains on every held-out profile, the formula on the trajectory
    sc = load_scenario("example2").with_gains(res.gains)
    rhos = []
    for d in validation_draws(spec, 3):
        one = apply_variation(sc, variation(d, 3))
        r = simulate(one, horizon=8.0, rtol=1e-6, atol=1e-9, requirement=SETTLE)
        rhos.append(r.info["requirement"]["robustness"])
    assert v["failures"] == sum(r < 0 for r in rhos)
    assert "STL formula" in (tmp_path / "t" / "report.md").read_text()
    bad = tmp_path / "bad.toml"
    free = "L = {low = 1.0, high = 10.0}"
    bad.write_text(TUNE.format(controller="domination", free=free, stl="always(nubar1_2 < 1)"))
    with pytest.raises(InputError, match="no signal 'nubar1_2'"):
        tune(bad, out=tmp_path / "b", progress=False, plots=False)


def test_sweep_stable_iff_the_requirement_holds(tmp_path):
    from resilient_dsc.sweeps import sweep

    spec = {
        "scenario": "example2",
        "controllers": ["proposed"],
        "horizon": 8.0,
        "rtol": 1e-6,
        "atol": 1e-9,
        "requirement": SETTLE,
        "grid": {"phi_amplitude": {"values": [0.0, 0.8]}, "phi_frequency": {"values": [20.0]}},
    }
    table = sweep(spec, out=tmp_path / "s", workers=None, progress=False, plots=False)
    rows = table.to_pylist()
    assert len(rows) == 2
    for r in rows:
        assert (r["status"] == "stable") == (r["robustness"] >= 0)
    # independently: the formula on the trajectory of the same scenario
    from resilient_dsc.sim.batch import sine_sensitivity

    sc = load_scenario("example2")
    for r in rows:
        a = r["phi_amplitude"]
        one = sc.with_sensitivities([sine_sensitivity(a, 20.0, 0.0)] * 3)
        res = simulate(one, horizon=8.0, rtol=1e-6, atol=1e-9, requirement=SETTLE)
        assert res.info["requirement"]["robustness"] == pytest.approx(r["robustness"], rel=1e-6)


@pytest.mark.slow
def test_falsify_with_stl_finds_the_domination_weak_spot(tmp_path):
    """tuning/falsify_example2_domination_stl.toml (24 trials): slow, deep variations."""
    from pathlib import Path

    shipped = Path(__file__).parents[2] / "tuning" / "falsify_example2_domination_stl.toml"
    res = falsify(shipped, out=tmp_path / "f", trials=24, progress=False)
    assert res.violated and res.margin < 0
    w = res.worst["params"]
    assert w["phi_amplitude"] > 0.5 and w["phi_frequency"] < 2.0
    assert res.report["reproduced"]["agrees"] is True
    for name in ("trajectory.png", "violation.png", "worst.toml"):
        assert (tmp_path / "f" / name).exists()
