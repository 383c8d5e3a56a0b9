"""Never worse than the start: a choice its starting gains dominate on the held-out profiles
is not handed over (tune writes the starting gains to tuned.toml and says so)."""

from __future__ import annotations

import json

import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.tuning import tune, tune_spec_from_dict
from resilient_dsc.tuning.validate import compare_with_start

from .helpers import write_spec

pytest.importorskip("optuna")


def _row(u: float, iae: float, status: str = "stable") -> dict:
    return {
        "status": status,
        "max_abs_u": u,
        "iae_x1": iae,
        "ultimate_bound": 0.001,
        "settling_time": 1.0,
    }


def _spec(minimize):
    return tune_spec_from_dict(
        {
            "scenario": "example2",
            "trials": 1,
            "free": {"D": {"low": 1.0, "high": 10.0}},
            "uncertainty": {
                "samples": 1,
                "phi_amplitude": {"uniform": [0.0, 0.5]},
                "phi_frequency": {"uniform": [1.0, 2.0]},
            },
            "objective": {"minimize": minimize, "risk": "worst"},
            "constraints": {"stable_bound": 0.05},
        }
    )


def test_dominance_on_held_out_measures():
    pareto = _spec(["max_abs_u", "iae_x1"])
    # the case of the issue: tuned worse on both objectives, both with no failure
    tuned = [_row(1279.0, 2.18), _row(900.0, 1.0)]
    start = [_row(940.0, 0.24), _row(800.0, 0.2)]
    c = compare_with_start(pareto, tuned, start)
    assert c["start_dominates"] and c["start"][0] == c["tuned"][0] == 0.0
    assert "1279" in c["why"] and "940" in c["why"]
    # a trade-off (better peak |u|, worse IAE) is not dominated
    c = compare_with_start(pareto, [_row(500.0, 2.0)], [_row(940.0, 0.24)])
    assert not c["start_dominates"] and "iae_x1" in c["why"]
    # fewer failures beat any objective value
    c = compare_with_start(pareto, [_row(1.0, 0.1, "unstable")], [_row(940.0, 0.24)])
    assert not c["start_dominates"]
    c = compare_with_start(pareto, [_row(940.0, 0.24, "unstable")], [_row(940.0, 0.24)])
    assert c["start_dominates"]
    # equal everywhere: not dominated (the choice is handed over, it changes nothing)
    assert not compare_with_start(pareto, start, start)["start_dominates"]
    # single weighted objective
    single = _spec({"max_abs_u": 1.0, "iae_x1": 10.0})
    assert compare_with_start(single, tuned, start)["start_dominates"]


def test_tune_hands_over_the_starting_gains_when_they_dominate(tmp_path, capsys):
    # the search may only try D in [8, 10]: far more control effort than the scenario's D = 2
    spec = write_spec(tmp_path, trials=2, batch=2)
    text = spec.read_text().replace(
        "D = {low = 1.0, high = 10.0, log = true}", "D = {low = 8.0, high = 10.0, log = true}"
    )
    spec.write_text(text)
    out = tmp_path / "out"
    code = cli_main(["tune", str(spec), "--out", str(out), "--in-process", "--quiet", "--no-plots"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert report["handed_over"] == "start"
    assert report["start_comparison"]["start_dominates"] is True
    assert report["chosen"]["params"]["D"] >= 8.0  # the search's choice, kept in the report
    assert "not a trial" in report["start_trial"]  # D = 2 lies outside the bounds
    # tuned.toml holds the scenario's own gains, and says why
    own = load_scenario("example2")
    tuned = load_scenario(out / "tuned.toml")
    assert [s.controller for s in tuned.subsystems] == [s.controller for s in own.subsystems]
    assert "starting gains stand" in (out / "tuned.toml").read_text()
    assert "The starting gains stand" in (out / "report.md").read_text()
    assert lines[-1].startswith("the starting gains stand")
    # the verdict is the handed-over gains' (the scenario's own row of the validation)
    own_row = next(r for r in report["validation"] if r["gains"] == "scenario's own")
    assert report["verdict"]["failures"] == own_row["not_stable"]


def test_start_is_trial_zero_and_a_better_choice_is_handed_over(tmp_path):
    res = tune(
        write_spec(tmp_path, trials=4, batch=2), out=tmp_path / "o", progress=False, plots=False
    )
    r = res.report
    assert r["start_trial"].startswith("trial #0")
    assert r["handed_over"] in ("start", "tuned")
    assert res.start_stands is (r["handed_over"] == "start")
    if not res.start_stands:
        assert res.gains[0].D == pytest.approx(res.params["D"])
