"""``tune`` with ``[falsify]``: the falsifier finds the weak spot of gains tuned on a tiny
training set, the loop removes it, a rerun resumes; gains that fail held-out validation are
never written as tuned.toml (exit 5)."""

from __future__ import annotations

import json

import pytest

from resilient_dsc import load_scenario, simulate, tune
from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError
from resilient_dsc.tuning import load_tune_spec
from resilient_dsc.tuning.verdict import runs_needed, upper_bound

from .helpers import spec_text

LOOP = "[falsify]\nrounds = 3\ntrials = 24\nadd = 4\nretune_trials = 16\n"


def _spec(tmp_path, extra: str = LOOP):
    """Two training profiles and a tight bound: the first choice breaks on deep profiles."""
    text = spec_text(trials=16, batch=8, samples=2, horizon=10.0, rtol=1e-4, atol=1e-7, extra=extra)
    text = (
        text.replace("stable_bound = 0.05", "stable_bound = 0.005")
        .replace("[0.0, 0.6]", "[0.0, 0.9]")
        .replace("samples = 4\n", "samples = 50\n")
    )
    path = tmp_path / "loop.toml"
    path.write_text(text)
    return path


def test_loop_finds_and_removes_the_weak_spot_and_resumes(tmp_path):
    spec = _spec(tmp_path)
    res = tune(spec, out=tmp_path / "out", progress=False, plots=False)
    rounds = res.report["falsify_rounds"]
    assert rounds[0]["violated"] and rounds[0]["worst_ultimate_bound"] >= 0.005
    assert not rounds[-1]["violated"] and rounds[-1]["margin"] > 0  # the loop stopped clean
    assert len(rounds) >= 2 and res.report["training"]["counterexamples"] > 0
    assert res.report["chosen"]["study"] == f"loop/round-{len(rounds) - 1}"
    # the final gains hold on the profile that broke the first choice (run from its worst.toml)
    first_worst = tmp_path / "out" / "falsify-1" / "worst.toml"
    sc = load_scenario(first_worst).with_gains(res.gains)
    ub = max(s["ultimate_bound"] for s in simulate(sc).summary())
    assert ub < 0.005
    assert res.passed is True and res.tuned_path is not None and res.failed_path is None
    v = res.report["verdict"]
    assert v["failures"] == 0 and v["runs"] == 50
    assert v["failure_rate_upper_bound"] == pytest.approx(1 - 0.05 ** (1 / 50))
    assert "Falsify round 1" in (tmp_path / "out" / "report.md").read_text()
    # a rerun resumes: nothing new is evaluated, the same gains come out
    again = tune(spec, out=tmp_path / "out", progress=False, plots=False)
    assert again.report["sessions"][-1]["trials_run"] == 0
    assert again.params == res.params and again.report["falsify_rounds"] == rounds


def test_failed_validation_is_not_tuned_toml_and_exits_5(tmp_path, capsys):
    spec = _spec(tmp_path, extra="")  # no loop: the first choice breaks held-out profiles
    out = tmp_path / "out"
    code = cli_main(["tune", str(spec), "--out", str(out), "--in-process", "--quiet", "--no-plots"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 5
    assert lines[-1].startswith("FAILED validation: ") and "not tuned.toml" in lines[-1]
    assert not (out / "tuned.toml").exists()
    text = (out / "failed-validation.toml").read_text()
    assert text.startswith("# FAILED VALIDATION: ")
    rep = json.loads((out / "report.json").read_text())
    k = rep["verdict"]["failures"]
    assert k > 0 and rep["verdict"]["failure_rate_upper_bound"] == pytest.approx(upper_bound(k, 50))
    assert "failed-validation.toml" in rep["files"] and "tuned.toml" not in rep["files"]


def test_clopper_pearson_numbers():
    assert upper_bound(0, 299) < 0.01 <= upper_bound(0, 298)
    assert runs_needed(0) == 299
    n = runs_needed(3)
    assert upper_bound(3, n) < 0.01 <= upper_bound(3, n - 1)
    assert upper_bound(5, 5) == 1.0


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ("[falsify]\nrounds = 0\n", "falsify.rounds", "must be >= 1"),
        ("[falsify]\nbudget = 3\n", "falsify.budget", "unknown key"),
        ('[falsify]\nsampler = "nsga2"\n', "falsify.sampler", "must be one of"),
        ("[falsify]\nadd = 1.5\n", "falsify.add", "expected an integer"),
    ],
)
def test_bad_falsify_table_one_line_exit_2(tmp_path, capsys, table, field, words):
    path = _spec(tmp_path, extra=table)
    with pytest.raises(InputError, match=field):
        load_tune_spec(path)
    code = cli_main(["tune", str(path), "--out", str(tmp_path / "o"), "--in-process"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"error: {path}: {field}: ") and words in err[0]


def test_tune_package_alone_takes_the_falsifier_as_an_argument(tmp_path):
    """``tune`` sits below ``falsify``: its own entry point never imports the falsifier."""
    from resilient_dsc.tuning.api import tune as tune_alone

    with pytest.raises(InputError, match=r"\[falsify\] table needs a falsifier"):
        tune_alone(_spec(tmp_path), out=tmp_path / "out", progress=False, plots=False)
