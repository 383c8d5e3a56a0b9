"""Atomic writes: a run killed mid-write leaves the previous files or complete new ones."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from resilient_dsc._atomic import atomic_path, atomic_write, write_bytes, write_text
from resilient_dsc.cli import main as cli

HERE = Path(__file__).parent
SCENARIO = "example2"
HORIZON = "0.5"


def _rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[0] == "t" and all(len(r) == len(header) for r in body), "torn row"
    return body


def _run_args(out: Path, step: str) -> list[str]:
    return [
        "run",
        SCENARIO,
        "--horizon",
        HORIZON,
        "--output-step",
        step,
        "--out",
        str(out),
        "--no-plots",
        "--rtol",
        "1e-6",
        "--atol",
        "1e-8",
    ]


def _stalling_child(
    tmp_path: Path, stall_row: int, args: list[str], *, plain: bool = False
) -> tuple[subprocess.Popen, Path]:
    """The wrapper script as a child process (its own session: nothing leaks on a kill)."""
    signal_file = tmp_path / "inside-write"
    flags = ["--plain"] if plain else []
    wrapper = [sys.executable, str(HERE / "_stalling_run.py"), str(signal_file), str(stall_row)]
    proc = subprocess.Popen(
        [*wrapper, *flags, "--", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    return proc, signal_file


def _wait_for(proc: subprocess.Popen, signal_file: Path, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while not signal_file.exists():
        if proc.poll() is not None:
            pytest.fail(f"child exited {proc.returncode} before the write: {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("child never reached the write")
        time.sleep(0.05)


def _kill_mid_write(tmp_path: Path, out: Path, *, plain: bool = False) -> Path:
    """Run into ``out`` (501 rows), SIGKILL while row 300 of trajectory.csv is written;
    return the file the child was writing into."""
    proc, signal_file = _stalling_child(tmp_path, 300, _run_args(out, "0.001"), plain=plain)
    try:
        _wait_for(proc, signal_file)
        os.kill(proc.pid, signal.SIGKILL)  # inside the write of trajectory.csv
    finally:
        proc.wait(timeout=60)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    return Path(signal_file.read_text())


def _previous_run(out: Path, capsys) -> tuple[bytes, bytes]:
    assert cli(_run_args(out, "0.01")) == 0  # the previous, complete run: 51 rows
    capsys.readouterr()
    assert len(_rows(out / "trajectory.csv")) == 51
    return (out / "trajectory.csv").read_bytes(), (out / "summary.json").read_bytes()


def test_run_killed_mid_write_keeps_the_previous_files(tmp_path, capsys):
    out = tmp_path / "out"
    before_csv, before_summary = _previous_run(out, capsys)
    partial = _kill_mid_write(tmp_path, out)

    # the kept files are exactly the previous ones, and complete
    assert (out / "trajectory.csv").read_bytes() == before_csv
    assert len(_rows(out / "trajectory.csv")) == 51
    assert (out / "summary.json").read_bytes() == before_summary
    json.loads(before_summary)
    # the write really was interrupted: its partial temporary file (hidden) is what was torn
    assert partial.parent == out and partial.name.startswith(".trajectory.")
    assert 0 < len(partial.read_text().splitlines()) - 1 < 501


def test_control_a_plain_write_is_torn(tmp_path, capsys):
    """The same kill with the atomic writer swapped for ``open``: the kept file is torn (so
    the test above can fail)."""
    out = tmp_path / "out"
    _previous_run(out, capsys)
    assert _kill_mid_write(tmp_path, out, plain=True) == out / "trajectory.csv"
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert 51 < len(rows) - 1 < 501  # neither the previous file nor the complete new one


def test_run_completed_replaces_with_the_complete_new_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli(_run_args(out, "0.01")) == 0
    # a child stalling after every row would have been killed; this one stalls never
    proc, signal_file = _stalling_child(tmp_path, 10**9, _run_args(out, "0.001"))
    proc.wait(timeout=300)
    proc.stderr.close()
    assert proc.returncode == 0 and not signal_file.exists()
    assert len(_rows(out / "trajectory.csv")) == 501
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert not list(out.glob(".*.tmp*")), "temporary files left behind"
    capsys.readouterr()


# ----------------------------------------------------------------------------- unit level
def test_exception_inside_the_block_leaves_the_target_untouched(tmp_path):
    target = tmp_path / "kept.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as fh:
            fh.write("new, half")
            raise RuntimeError("crash while writing")
    assert target.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["kept.csv"]


def test_writers_replace_completely_and_keep_permissions(tmp_path):
    target = tmp_path / "sub" / "a.json"
    write_text(target, '{"a": 1}\n')
    assert json.loads(target.read_text()) == {"a": 1}
    os.chmod(target, 0o640)
    write_bytes(target, b'{"a": 2}\n')
    assert json.loads(target.read_text()) == {"a": 2}
    assert target.stat().st_mode & 0o777 == 0o640
    new = tmp_path / "new.txt"
    write_text(new, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert new.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.json", "new.txt", "sub"]


def test_atomic_path_keeps_the_suffix_and_cleans_up(tmp_path):
    target = tmp_path / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".")
        tmp.write_bytes(b"\x89PNG")
    assert target.read_bytes() == b"\x89PNG"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"torn")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"\x89PNG"
    assert os.listdir(tmp_path) == ["fig.png"]
    with pytest.raises(ValueError):
        with atomic_write(target, "a"):
            pass


def test_figures_are_written_atomically(tmp_path):
    from resilient_dsc.plots import new_figure, save_figure

    fig = new_figure((2, 2))
    fig.add_subplot().plot([0, 1], [0, 1])
    path = save_figure(fig, tmp_path / "line.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    assert os.listdir(tmp_path) == ["line.png"]


def test_every_output_writer_goes_through_the_atomic_rename(tmp_path, monkeypatch):
    """Scenario files (check --suggest, tune), the C export, reproduce's comparison tables and
    figures of sweeps/tune/the real-loop study: a failure at the final rename leaves the
    previous file as it was (and no temporary file)."""
    import resilient_dsc._atomic as atomic
    from resilient_dsc.export_c import export_c
    from resilient_dsc.plots import new_figure, save_figure
    from resilient_dsc.scenarios import load_scenario
    from resilient_dsc.theory.toml_writer import write_scenario

    sc = load_scenario("example2")
    toml = write_scenario(sc, tmp_path / "s.toml")
    c_files = export_c("example2", 1, tmp_path / "c")
    fig = new_figure((2, 2))
    fig.add_subplot().plot([0, 1], [0, 1])
    png = save_figure(fig, tmp_path / "f.png", dpi=50, tight=False)
    before = {p: p.read_bytes() for p in (toml, png, *c_files)}

    def refuse(src, dst):
        raise OSError("disk full (test)")

    monkeypatch.setattr(atomic.os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        write_scenario(sc.replace(name="other"), toml)
    with pytest.raises(OSError, match="disk full"):
        export_c("example2", 1, tmp_path / "c", sample_period=0.005)
    with pytest.raises(OSError, match="disk full"):
        save_figure(fig, png)
    for p, data in before.items():
        assert p.read_bytes() == data
    assert not [p for p in tmp_path.rglob("*") if ".tmp" in p.name]
