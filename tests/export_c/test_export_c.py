"""C export: compile the generated controller with the system compiler and compare it with the
Python ``SampledController.step`` over recorded measurement sequences (to 1e-12)."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from resilient_dsc import load_scenario, simulate
from resilient_dsc.cli import main as cli
from resilient_dsc.control import DominationGains, make_controller
from resilient_dsc.export_c import generate_c
from resilient_dsc.realloop import SampledController

CC = next((c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc, clang) on PATH")
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Werror"]

DRIVER = r"""
#include <stdio.h>
#include "controller_{i}.h"
int main(void) {{
    controller_{i}_state st;
    double t, y;
    int first = 1, j;
    while (scanf("%lf %lf", &t, &y) == 2) {{
        if (first) {{ controller_{i}_init(&st, y); first = 0; }}
        printf("%.17g\n", controller_{i}_step(&st, t, y));
    }}
    for (j = 0; j < CONTROLLER_{i}_NSTATE; ++j) printf("%.17g\n", st.s[j]);
    return 0;
}}
"""


def _compile(code, tmp_path):
    h_name, c_name = code.names
    (tmp_path / h_name).write_text(code.header)
    (tmp_path / c_name).write_text(code.source)
    (tmp_path / "driver.c").write_text(DRIVER.format(i=code.i))
    exe = tmp_path / "driver"
    proc = subprocess.run(
        [CC, *CFLAGS, "-o", str(exe), c_name, "driver.c", "-lm"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return exe


def _run_c(exe, ts, ys):
    stdin = "".join(f"{t!r} {y!r}\n" for t, y in zip(ts, ys, strict=True))
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    vals = np.array([float(v) for v in out.stdout.split()])
    return vals[: len(ys)], vals[len(ys) :]


def _run_py(gains, Ts, ts, ys):
    sc = SampledController(make_controller(gains), Ts)
    us = np.array([sc.step(t, y) for t, y in zip(ts, ys, strict=True)])
    return us, sc.state


def _recorded(example, i, Ts, T=0.4, **kw):
    r = simulate(example, horizon=T, output_step=Ts, sample_period=Ts, **kw)
    return r.t[:-1].tolist(), r[f"ymeas{i}"][:-1].tolist()


def _check(gains, i, Ts, ts, ys, tmp_path):
    exe = _compile(generate_c(gains, i, Ts, "test"), tmp_path)
    u_c, s_c = _run_c(exe, ts, ys)
    u_py, s_py = _run_py(gains, Ts, ts, ys)
    assert np.abs(u_py).max() > 1.0  # a non-trivial sequence
    np.testing.assert_allclose(u_c, u_py, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s_c, s_py, rtol=1e-12, atol=1e-12)


@needs_cc
@pytest.mark.parametrize(
    "example, i, controller",
    [("example1", 2, "proposed"), ("example2", 1, "proposed"), ("example1", 1, "nonadaptive")],
)
def test_generated_c_matches_python_step(example, i, controller, tmp_path):
    Ts = 0.001
    from dataclasses import replace

    g = load_scenario(example).subsystems[i - 1].controller
    g = replace(g, adaptive=controller == "proposed")
    ts, ys = _recorded(example, i, Ts, noise={"std": 0.002, "seed": 3})
    _check(g, i, Ts, ts, ys, tmp_path)


@needs_cc
def test_generated_domination_c_matches_python_step(tmp_path):
    Ts = 0.002
    g = DominationGains(n=3, L=3.0)
    rng = np.random.default_rng(0)
    ts = (np.arange(300) * Ts).tolist()
    ys = (0.5 * np.cos(np.arange(300) * 0.05) + 0.01 * rng.standard_normal(300)).tolist()
    _check(g, 2, Ts, ts, ys, tmp_path)


@needs_cc
def test_cli_export_compiles_with_warnings_as_errors(tmp_path, capsys):
    rc = cli(
        [
            "export-c",
            "example2",
            "--subsystem",
            "3",
            "--out",
            str(tmp_path),
            "--sample-period",
            "0.005",
        ]
    )
    assert rc == 0 and "controller_3.c" in capsys.readouterr().out
    src = (tmp_path / "controller_3.c").read_text()
    assert re.findall(r"#include <([^>]+)>", src) == ["math.h"]  # dependency-free
    assert "static const double TS = 0.005;" in src
    assert "#include" not in (tmp_path / "controller_3.h").read_text()
    proc = subprocess.run(
        [CC, *CFLAGS, "-c", "controller_3.c"], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr


def test_cli_refuses_a_missing_subsystem(tmp_path, capsys):
    rc = cli(["export-c", "example2", "--subsystem", "4", "--out", str(tmp_path)])
    assert rc == 2
    assert "subsystem: 4 is not a subsystem (1..3)" in capsys.readouterr().err


def test_constants_round_trip_exactly():
    g = DominationGains(n=2, L=1.0 / 3.0)
    src = generate_c(g, 1, 0.1).source
    m = re.search(r"static const law_gains GAINS = \{([^,}]+),", src)  # L first
    assert float(m.group(1)) == 1.0 / 3.0
