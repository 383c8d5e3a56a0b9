"""Tiny studies in-process: same seed -> same trials, resume, interrupt, tuned.toml."""

from __future__ import annotations

import json

import pytest

from resilient_dsc.scenarios import load_scenario
from resilient_dsc.tuning import load_tune_spec, tune
from resilient_dsc.tuning import study as st
from resilient_dsc.tuning.space import distributions

from .helpers import write_spec

pytest.importorskip("optuna")


def complete_params(out, name="tiny"):
    import optuna
    from optuna.trial import TrialState

    s = optuna.load_study(study_name=name, storage=st.storage(out))
    trials = s.get_trials(deepcopy=False)
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    return [tuple(sorted(t.params.items())) for t in done], trials


def test_same_seed_same_trials_resume_and_tuned_toml(tmp_path, capsys):
    spec = write_spec(tmp_path, trials=4, batch=2)
    a = tune(spec, out=tmp_path / "a", progress=False, plots=False)
    b = tune(spec, out=tmp_path / "b", progress=False, plots=False)
    pa, _ = complete_params(tmp_path / "a")
    pb, _ = complete_params(tmp_path / "b")
    assert len(pa) == 4 and pa == pb  # same seed, same trials, same order
    assert a.params == b.params and a.validation == b.validation
    # the first trial is the scenario's own gains (D = 2, rho = 50 are inside the bounds)
    assert dict(pa[0]) == {"D": 2.0, "rho": 50.0}
    # tuned.toml round-trips through load_scenario with the chosen gains
    assert a.tuned_path is not None
    sc = load_scenario(a.tuned_path)
    for s, g in zip(sc.subsystems, a.gains, strict=True):
        assert s.controller == g
    assert sc.subsystems[0].controller.D == pytest.approx(a.params["D"])
    assert sc.subsystems[2].controller.rho == pytest.approx(a.params["rho"])
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert {r["gains"] for r in report["validation"]} >= {"tuned", "scenario's own"}
    assert report["validation_set"]["disjoint_from_training"] is True
    assert "| tuned |" in (tmp_path / "a" / "report.md").read_text()
    # another seed: other trials
    other = tune(
        write_spec(tmp_path, seed=2, name="s2.toml"),
        out=tmp_path / "c",
        progress=False,
        plots=False,
        validate=False,
    )
    assert other.trials == 4
    assert complete_params(tmp_path / "c", "s2")[0][1:] != pa[1:]

    # rerunning the same command: nothing new is evaluated, nothing lost
    again = tune(spec, out=tmp_path / "a", progress=False, plots=False)
    pa2, trials = complete_params(tmp_path / "a")
    assert pa2 == pa and len(trials) == 4 and again.params == a.params
    # more trials continue the same study: the first 4 are kept as they were
    more = tune(spec, out=tmp_path / "a", trials=6, progress=False, plots=False, validate=False)
    pa3, _ = complete_params(tmp_path / "a")
    assert more.trials == 6 and pa3[:4] == pa and len(set(pa3)) == 6
    # ... and equal an uninterrupted 6-trial study
    d = tune(spec, out=tmp_path / "d", trials=6, progress=False, plots=False, validate=False)
    assert complete_params(tmp_path / "d")[0] == pa3 and d.trials == 6


def test_a_changed_spec_is_refused_in_the_same_folder(tmp_path):
    from resilient_dsc.errors import InputError

    tune(
        write_spec(tmp_path, trials=2),
        out=tmp_path / "o",
        progress=False,
        plots=False,
        validate=False,
    )
    with pytest.raises(InputError, match="holds study 'tiny', not 'other'; use a new --out"):
        tune(write_spec(tmp_path, trials=2, name="other.toml"), out=tmp_path / "o",
             progress=False, plots=False, validate=False)  # fmt: skip
    with pytest.raises(InputError, match="study: this folder holds study 'tiny' of a different"):
        tune(
            write_spec(tmp_path, trials=2, samples=3),
            out=tmp_path / "o",
            progress=False,
            plots=False,
            validate=False,
        )


def _fake_values(t):  # a cheap stand-in for the batch runs: deterministic in the params
    x = t.params["D"] + t.params["rho"]
    return [x], [-1.0], {"worst_max_abs_u": x}


class _Killed(BaseException):
    """Stands for SIGKILL: nothing in the driver runs after it (trials stay RUNNING)."""


def _interrupting(at: int, exc: type[BaseException]):
    calls = {"n": 0}

    def evaluate(ts):
        calls["n"] += 1
        if calls["n"] == at:
            raise exc
        return [_fake_values(t) for t in ts]

    return evaluate


def _run(spec, out, evaluate):
    study = st.open_study(spec, out, "fp")
    st.recover(study)
    st.optimise(spec, study, distributions(spec, 3), evaluate)
    return study


def _seq(study):
    return [tuple(sorted(t.params.items())) for t in st.counted(study)]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, _Killed])
def test_interrupted_round_is_requeued_and_continues_identically(tmp_path, exc):
    """Ctrl-C (KeyboardInterrupt) and a killed driver (trials left RUNNING) mid-round resume
    exactly as an uninterrupted study: no finished trial lost or repeated."""
    from optuna.trial import TrialState

    spec = load_tune_spec(write_spec(tmp_path, trials=8, batch=2))
    ref = _run(spec, tmp_path / "ref", _interrupting(0, KeyboardInterrupt))
    with pytest.raises(exc):
        _run(spec, tmp_path / "x", _interrupting(3, exc))
    left = tmp_path / "x"
    states = [t.state for t in st.open_study(spec, left, "fp").get_trials()]
    if exc is _Killed:
        assert states.count(TrialState.RUNNING) == 2
    else:  # Ctrl-C: the round in flight is already failed and enqueued again
        assert states.count(TrialState.WAITING) == 2
    resumed = _run(spec, left, _interrupting(0, KeyboardInterrupt))
    assert _seq(resumed) == _seq(ref) and len(set(_seq(ref))) == 8
    failed = [t for t in resumed.get_trials() if t.state == TrialState.FAIL]
    assert len(failed) == 2 and all(t.user_attrs.get("interrupted") for t in failed)
    assert not resumed.get_trials(states=(TrialState.RUNNING, TrialState.WAITING))


def test_killed_twice_in_the_same_round_keeps_the_same_trials(tmp_path):
    spec = load_tune_spec(write_spec(tmp_path, trials=8, batch=2))
    ref = _run(spec, tmp_path / "ref", _interrupting(0, KeyboardInterrupt))
    with pytest.raises(_Killed):
        _run(spec, tmp_path / "x", _interrupting(3, _Killed))
    with pytest.raises(_Killed):  # killed again while rerunning the requeued round
        _run(spec, tmp_path / "x", _interrupting(1, _Killed))
    resumed = _run(spec, tmp_path / "x", _interrupting(0, KeyboardInterrupt))
    # the same trials; within the twice-interrupted round the order may differ
    assert sorted(_seq(resumed)) == sorted(_seq(ref)) and len(set(_seq(resumed))) == 8
    assert _seq(resumed)[:4] == _seq(ref)[:4] and _seq(resumed)[6:] == _seq(ref)[6:]


def test_retry_failed_reruns_exactly_the_failed_trials(tmp_path):
    spec = load_tune_spec(write_spec(tmp_path, trials=6, batch=2))
    dists = distributions(spec, 3)
    study = st.open_study(spec, tmp_path / "o", "fp")

    def flaky(ts):
        return ["RuntimeError: boom" if t.params["D"] > 5 else _fake_values(t) for t in ts]

    st.optimise(spec, study, dists, flaky)
    bad = {t.number: t.params for t in st.counted(study) if "error" in t.user_attrs}
    assert bad, "some trial should have D > 5"
    retried = st.retry_failed(study)
    assert sorted(retried) == sorted(bad)
    assert len(st.counted(study)) == 6 - len(bad)  # superseded: no longer counted
    st.optimise(spec, study, dists, lambda ts: [_fake_values(t) for t in ts])
    counted = st.counted(study)
    assert len(counted) == 6 and not any("error" in t.user_attrs for t in counted)
    rerun = [t for t in counted if "retry_of" in t.user_attrs]
    assert sorted(t.user_attrs["retry_of"] for t in rerun) == sorted(bad)
    for t in rerun:
        assert t.params == bad[t.user_attrs["retry_of"]]
    assert st.retry_failed(study) == []  # nothing left to retry


@pytest.mark.slow
def test_every_output_with_figures_and_suggest(tmp_path, capsys):
    from resilient_dsc.cli import main as cli_main

    spec = write_spec(tmp_path, trials=4, batch=2, suggest=True)
    code = cli_main(["tune", str(spec), "--out", str(tmp_path / "o"), "--in-process"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "trial" in captured.err  # the progress bar went to stderr
    for name in ("study.journal", "report.md", "report.json", "tuned.toml", "pareto.png",
                 "convergence.png", "trajectories.png"):  # fmt: skip
        assert (tmp_path / "o" / name).stat().st_size > 0, name
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    labels = [r["gains"] for r in report["validation"]]
    assert labels[:2] == ["tuned", "scenario's own"]
    assert "check --suggest" in labels or "not validated" in report["suggest_note"]
    assert "failing" in report["theorem"]
    assert cli_main(["check", str(tmp_path / "o" / "tuned.toml"), "--u-max", "50"]) in (0, 1)
