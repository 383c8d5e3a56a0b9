"""The falsifier finds Example 2's known weak spot of the domination design, writes a
worst.toml that ``run`` reproduces, resumes without redoing trials, and exits 4 / 0."""

from __future__ import annotations

import json

import pytest

from resilient_dsc import falsify, load_scenario, simulate
from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError

from .helpers import domination_spec


def _bound(path) -> float:
    res = simulate(load_scenario(path))  # what `resilient-dsc run worst.toml` runs
    assert res.status == "ok"
    return max(s["ultimate_bound"] for s in res.summary())


def test_finds_the_slow_deep_weak_spot_and_worst_toml_reproduces_it(tmp_path):
    """Domination (L = 3) breaks under slow deep sensitivity variations (docs/sweeps.md)."""
    res = falsify(domination_spec(tmp_path, trials=24), out=tmp_path / "f", progress=False)
    assert res.violated and res.first_violation is not None and res.first_violation <= 24
    w = res.worst
    assert w["metrics"]["ultimate_bound"] >= 0.1
    assert res.margin == pytest.approx(-w["violation"]) and res.margin < 0
    # the weak spot is where the map puts it: deep and slow
    assert w["params"]["phi_amplitude"] > 0.5 and w["params"]["phi_frequency"] < 2.0
    ub = _bound(res.worst_path)
    assert ub == pytest.approx(w["metrics"]["ultimate_bound"], rel=1e-2)
    rep = json.loads((tmp_path / "f" / "report.json").read_text())
    assert rep["reproduced"]["agrees"] is True
    assert len(rep["history"]) == 24 and [h["index"] for h in rep["history"]] == list(range(1, 25))
    for name in ("report.md", "worst.toml", "trajectory.png", "violation.png"):
        assert (tmp_path / "f" / name).exists()
    assert "Violation found" in (tmp_path / "f" / "report.md").read_text()


@pytest.mark.parametrize("sampler", ["cmaes", "tpe"])
def test_resume_continues_and_equals_an_uninterrupted_search(tmp_path, sampler):
    spec = domination_spec(tmp_path, trials=16, sampler=sampler, seed=3)
    a = falsify(spec, out=tmp_path / "a", progress=False, plots=False)
    again = falsify(spec, out=tmp_path / "a", progress=False, plots=False)
    assert again.report["sessions"][-1]["trials_run"] == 0  # nothing redone
    more = falsify(spec, out=tmp_path / "a", trials=32, progress=False, plots=False)
    assert more.trials == 32 and more.report["sessions"][-1]["trials_run"] == 16
    whole = falsify(spec, out=tmp_path / "b", trials=32, progress=False, plots=False)
    params = [h["params"] for h in more.report["history"]]
    assert params[:16] == [h["params"] for h in a.report["history"]]
    assert params == [h["params"] for h in whole.report["history"]]


def test_folder_of_another_spec_is_refused(tmp_path):
    spec = domination_spec(tmp_path, trials=8)
    falsify(spec, out=tmp_path / "f", progress=False, plots=False)
    spec.write_text(spec.read_text().replace("stable_bound = 0.1", "stable_bound = 0.2"))
    with pytest.raises(InputError, match="different spec"):
        falsify(spec, out=tmp_path / "f", progress=False, plots=False)


def test_cli_exit_codes(tmp_path, capsys):
    spec = domination_spec(tmp_path, trials=16)
    code = cli_main(["falsify", str(spec), "--out", str(tmp_path / "v"), "--in-process", "--quiet"])
    out = capsys.readouterr().out
    assert code == 4, out
    assert "violation found" in out.splitlines()[-1] and "reproduces: yes" in out
    # fast variations do not break it: nothing found, margin > 0, exit 0
    text = (
        spec.read_text().replace("[0.2, 20.0]", "[8.0, 20.0]").replace("[0.0, 0.9]", "[0.0, 0.3]")
    )
    spec.write_text(text)
    code = cli_main(
        [
            "falsify",
            str(spec),
            "--out",
            str(tmp_path / "ok"),
            "--in-process",
            "--quiet",
            "--no-plots",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    last = out.strip().splitlines()[-1]
    assert last.startswith("no violation found in 16 trials; margin ")
    assert float(last.split("margin ")[1].split()[0]) > 0
