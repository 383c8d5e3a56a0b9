"""The command line: run, list, reproduce, error handling."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from resilient_dsc.cli import main as cli


def test_run_writes_csv_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = cli(["run", "example2", "--horizon", "3", "--output-step", "0.05", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "example2" in text and "proposed" in text and "RHS calls" in text
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x1_1", "x1_2"] and header[-1] == "phi3"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and len(summary["subsystems"]) == 3
    assert summary["stats"]["method"] == "DOP853"
    for name in ("states.png", "estimates.png", "inputs.png", "pihat.png"):
        assert (out / name).stat().st_size > 10_000


def test_run_controller_override_prints_chosen_L(tmp_path, capsys):
    code = cli(
        [
            "run",
            "example2",
            "--controller",
            "domination",
            "--horizon",
            "2",
            "--out",
            str(tmp_path),
            "--no-plots",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "domination" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["info"]["domination_L"] == [3.0, 3.0, 3.0]


def test_bad_flag_value_is_one_line_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        cli(["run", "example2", "--horizon", "-1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: resilient-dsc run: argument --horizon") and err.count("\n") == 1


def test_unknown_scenario_exit_2(capsys):
    assert cli(["run", "nonexistent_example"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: nonexistent_example: scenario:") and err.count("\n") == 1


def test_python_dash_m_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "resilient_dsc", "list"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and "example1" in proc.stdout


@pytest.mark.slow
def test_reproduce_writes_all_fourteen_figures(tmp_path):
    code = cli(["reproduce", "--out", str(tmp_path)])
    assert code == 0
    for k in range(1, 15):
        assert (tmp_path / f"fig{k:02d}.png").stat().st_size > 10_000
    for ex in ("example1", "example2"):
        for c in ("proposed", "domination", "nonadaptive"):
            assert (tmp_path / f"{ex}_{c}.csv").exists()
    rows = json.loads((tmp_path / "comparison.json").read_text())
    assert len(rows) == 3 * 2 + 3 * 3


def test_warm_compiles_the_named_jobs_and_says_where_they_are_cached(capsys):
    from resilient_dsc.sim import engine_cache_dir

    assert cli(["warm", "--jobs", "sampled", "--processes", "1"]) == 0
    out, err = capsys.readouterr()
    assert "warm: 1 job(s) (sampled) on 1 process(es)" in err
    assert "engine: sampled ready in" in err
    assert out.strip().endswith(f"cached in {engine_cache_dir()}")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--jobs", "nope,explicit"], "--jobs: unknown job(s) nope; known: explicit, stiff"),
        (["--all", "--jobs", "explicit"], "--jobs and --all: give one of them"),
        (["--jobs", " , "], "--jobs: give at least one job"),
        (["--processes", "0"], "--processes: must be >= 1, got 0"),
    ],
)
def test_warm_refuses_bad_input_before_compiling(argv, message, capsys):
    try:
        code = cli(["warm", *argv])
    except SystemExit as exc:  # argparse's own checks (--processes)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and "ready in" not in err
