"""Bad files on the command line: exit code 2, one ``error:`` line, no traceback (unless
``--debug``). Every hostile case runs in-process through ``cli.main``; one case per
command also runs as a real subprocess (stderr as the user sees it, warnings included)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from resilient_dsc.cli import main as cli
from resilient_dsc.errors import InputError

SCENARIO_OK = (
    'x0 = [0.5, 0.0]\nsensitivity = "1"\npsi = ["0", "0"]\n'
    '[subsystems.controller]\ntype = "domination"\nL = 2.0\n'
)

BAD_SCENARIOS = {
    "random_bytes": b"\x00\xff\xfe[[==]]\x80garbage\n",
    "deep_arrays": b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n",
    "huge_integer": ("horizon = 1" + "0" * 400 + "\n[[subsystems]]\n" + SCENARIO_OK).encode(),
    "dunder_import": (
        "[[subsystems]]\n" + SCENARIO_OK.replace('"1"', "\"__import__('os').system('true')\"")
    ).encode(),
    "huge_power": ("[constants]\nc = '9**9**9'\n[[subsystems]]\n" + SCENARIO_OK).encode(),
    "newline_key": ('"a\\nb" = 1\n[[subsystems]]\n' + SCENARIO_OK).encode(),
    "fault_type_list": (
        "[[subsystems]]\n" + SCENARIO_OK + '[subsystems.fault]\ntype = ["step"]\n'
    ).encode(),
    "bad_literal": ("[[subsystems]]\n" + SCENARIO_OK.replace('"1"', '"1e3t"')).encode(),
}

BAD_SPECS = {
    "random_bytes": b"\xff\x00scenario = = =\n",
    "deep_tables": b"x = " + b"{a=" * 3000 + b"1" + b"}" * 3000 + b"\n",
    "huge_num": (
        b'scenario = "example2"\nstable_bound = 0.1\n[grid]\n'
        b"phi_amplitude = {start = 0.0, stop = 0.9, num = 1000000000000}\nphi_frequency = 1.0\n"
    ),
    "overflowing_spacing": (
        b'scenario = "example2"\nstable_bound = 0.1\n[grid]\n'
        b"x0_scale = {start = -1e308, stop = 1e308, num = 3}\n"
    ),
}


def _cli(*args, cwd):
    env = {**os.environ, "PYTHONWARNINGS": "default"}  # warnings must not add lines either
    return subprocess.run(
        [sys.executable, "-m", "resilient_dsc", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def _assert_one_error_line(code, out, source):
    assert code == 2, (code, out.err if hasattr(out, "err") else out.stderr)
    stdout, stderr = (out.out, out.err) if hasattr(out, "err") else (out.stdout, out.stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"error: {source}: "), lines[0]
    assert "Traceback" not in stdout + stderr


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_scenario_file(tmp_path, monkeypatch, capsys, command, case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.toml").write_bytes(BAD_SCENARIOS[case])
    extra = ["--out", "out", "--no-plots"] if command == "run" else []
    code = cli([command, "bad.toml", *extra])
    _assert_one_error_line(code, capsys.readouterr(), "bad.toml")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_sweep_spec(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad_spec.toml").write_bytes(BAD_SPECS[case])
    code = cli(["sweep", "bad_spec.toml", "--out", "out"])
    _assert_one_error_line(code, capsys.readouterr(), "bad_spec.toml")


@pytest.mark.parametrize(
    "args, name, data",
    [
        (["run", "bad.toml", "--out", "out"], "bad.toml", BAD_SCENARIOS["deep_arrays"]),
        (["check", "bad.toml"], "bad.toml", BAD_SCENARIOS["bad_literal"]),
        (["sweep", "bad_spec.toml", "--out", "out"], "bad_spec.toml", BAD_SPECS["huge_num"]),
    ],
)
def test_subprocess(tmp_path, args, name, data):
    (tmp_path / name).write_bytes(data)
    proc = _cli(*args, cwd=tmp_path)
    _assert_one_error_line(proc.returncode, proc, name)
    assert not (tmp_path / "out").exists()


def test_debug_shows_the_traceback(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.toml").write_bytes(BAD_SCENARIOS["huge_integer"])
    with pytest.raises(InputError, match="horizon: must be finite"):
        cli(["--debug", "check", "bad.toml"])
