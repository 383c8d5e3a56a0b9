"""FMU export: validation by FMPy, the C right-hand side against ClosedLoop.rhs, refusals."""

from __future__ import annotations

import shutil
import subprocess
import zipfile

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from resilient_dsc import load_scenario  # noqa: E402
from resilient_dsc.cli import main as cli  # noqa: E402
from resilient_dsc.control import DominationGains, make_controller  # noqa: E402
from resilient_dsc.expr import FUNCTIONS, parse  # noqa: E402
from resilient_dsc.fmi import export_fmu  # noqa: E402
from resilient_dsc.fmi import package as fmu_package  # noqa: E402
from resilient_dsc.fmi.c_expr import C_FUNCTIONS, emit_c  # noqa: E402
from resilient_dsc.scenarios.schema import scenario_from_dict  # noqa: E402
from resilient_dsc.sim.closed_loop import ClosedLoop  # noqa: E402
from resilient_dsc.sim.simulate import resolve_gains  # noqa: E402

from ._master import me_derivatives, open_slave  # noqa: E402

CC = fmu_package.find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc, clang) on PATH")
USER = "examples/coupled_oscillators.toml"
SCENARIOS = ["example1", "example2", USER]


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[2]


def _scenario(name):
    return load_scenario(_root() / name if name.endswith(".toml") else name)


@needs_cc
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_fmu_validates(name, tmp_path):
    sc = _scenario(name)
    paths = [export_fmu(sc, tmp_path).path]
    paths += [export_fmu(sc, tmp_path, subsystem=i).path for i in range(1, sc.N + 1)]
    for path in paths:
        assert validate_fmu(str(path)) == [], path
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
        assert {"modelDescription.xml", "sources/model.c", "sources/fmi2Functions.h"} <= names
        assert any(n.startswith("binaries/linux64/") for n in names) or not any(
            n.startswith("binaries/") for n in names
        )
    md = read_model_description(str(paths[0]))
    assert (
        md.numberOfContinuousStates
        == ClosedLoop(sc.plant, [make_controller(g) for g in resolve_gains(sc, None)]).n_states
    )
    names = {v.name for v in md.modelVariables}
    assert {"x1_1", "u1", "y1", "phi1", "x1_1_0", "D1", "b1_1", "kappa1_2"} <= names
    ctrl = read_model_description(str(paths[1]))
    causality = {v.name: v.causality for v in ctrl.modelVariables}
    assert causality["y1"] == "input" and causality["u1"] == "output"
    assert causality["Ts"] == "parameter"
    (u,) = [o for o in ctrl.outputs if o.variable.name == "u1"]
    assert [d.name for d in u.dependencies] == ["y1"]  # direct feedthrough


def _every_function_scenario():
    psi2 = (
        "sin(x1_1) + cos(x1_2) + tan(0.3*x1_1) + exp(-x1_2^2) + log(1 + x1_1^2) "
        "+ ln(2 + cos(t)) + sqrt(1 + x2_1^2) + abs(x1_2) + tanh(u1) + sinh(0.1*x1_1) "
        "+ cosh(0.1*x1_2) + atan(x2_1) + atan2(x1_1, 1 + x1_2^2) + min(x1_1, x2_1) "
        "+ max(x1_2, 0.5) + sign(x1_1 - 0.1) + x1_1^3 + (1 + x1_2^2)^0.5 + x2_1 / (2 + t)"
    )
    sub = {
        "sensitivity": "1 + 0.3*sin(2*t)",
        "controller": {
            "type": "proposed",
            "D": 2.0,
            "b": [2.0, 1.0],
            "alpha": [4.0, 1.5],
            "kappa": 0.01,
            "delta": 1.0,
            "rho": 10.0,
            "sigma": 1e-4,
            "k": [0.0, 1.0],
        },
    }
    return scenario_from_dict(
        {
            "name": "every-function",
            "subsystems": [
                {**sub, "x0": [0.3, 0.1], "psi": ["0", psi2]},
                {**sub, "x0": [-0.2, 0.0], "psi": ["0.1*x1_1", "-x2_2^2 + u2"]},
            ],
        }
    )


def _mixed(sc):
    """Subsystem 1 proposed, subsystem 2 domination (L given)."""
    return sc.with_gains([sc.subsystems[0].controller, DominationGains(n=2, L=3.0)])


@needs_cc
@pytest.mark.parametrize("controller", [None, "mixed", "nonadaptive"])
def test_c_right_hand_side_equals_closed_loop_rhs(controller, tmp_path):
    """Every whitelisted function, every controller: the FMU's derivatives are the Python's."""
    sc = _every_function_scenario()
    if controller == "mixed":
        sc, controller = _mixed(sc), None
    path = export_fmu(sc, tmp_path, controller=controller).path
    assert path.name == "every_function.fmu"
    assert validate_fmu(str(path)) == []
    loop = ClosedLoop(sc.plant, [make_controller(g) for g in resolve_gains(sc, controller)])
    X0 = loop.initial_state()
    rng = np.random.default_rng(1)
    points = [(rng.uniform(0, 3), X0 + 0.5 * rng.standard_normal(X0.size)) for _ in range(20)]
    x0_fmu, derivs = me_derivatives(str(path), points)
    np.testing.assert_array_equal(x0_fmu, X0)  # method §3 initialisation
    for (t, X), dx in zip(points, derivs, strict=True):
        np.testing.assert_allclose(dx, loop.rhs(t, X), rtol=1e-14, atol=1e-13)


def test_the_c_function_table_is_the_grammar():
    assert set(C_FUNCTIONS) == set(FUNCTIONS)
    e = parse("2^x - sign(y)", {"x", "y"})
    assert emit_c(e, {"x": "a[0]", "y": "a[1]"}) == "(pow((2.0), a[0]) - rdsc_sign(a[1]))"


@needs_cc
def test_step_not_a_multiple_of_ts_is_refused_and_logged(tmp_path):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )

    messages = []

    def logger(env, name, status, category, message):
        messages.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    path = export_fmu("example2", tmp_path, subsystem=2, sample_period=0.002).path
    md, fmu = open_slave(str(path), callbacks=callbacks)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setReal([vr["y2"]], [0.5])
    fmu.doStep(0.0, 0.004)  # two samples: fine
    assert messages == []
    with pytest.raises(FMICallException):
        fmu.doStep(0.004, 0.003)
    assert len(messages) == 1
    assert "not a positive multiple of the sample period Ts = 0.002" in messages[0]
    fmu.freeInstance()


@needs_cc
def test_sources_compile_with_warnings_as_errors(tmp_path):
    for sub in (None, 1):
        path = export_fmu("example1", tmp_path, subsystem=sub, binary=False).path
        folder = tmp_path / f"x{sub}"
        with zipfile.ZipFile(path) as zf:
            zf.extractall(folder)
            assert not any(n.startswith("binaries/") for n in zf.namelist())
        proc = subprocess.run(
            [
                CC,
                "-std=c99",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-c",
                "model.c",
                "fmi2_glue.c",
            ],
            cwd=folder / "sources",
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr


def test_source_only_fmu_without_a_compiler(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(fmu_package, "find_compiler", lambda: None)
    rc = cli(["export-fmu", "example2", "--subsystem", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "example2_controller1.fmu" in out
    assert "note: no binary: no C compiler" in out
    assert validate_fmu(str(tmp_path / "example2_controller1.fmu")) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--subsystem", "4"], "subsystem: 4 is not a subsystem (1..3)"),
        (["--fmi-version", "3"], "fmi_version: FMI 3 is not generated"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, message, tmp_path, capsys):
    rc = cli(["export-fmu", "example2", "--out", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_a_controller_the_fmu_cannot_carry(tmp_path, capsys):
    sc = _every_function_scenario()
    dom = _mixed(sc)
    from resilient_dsc.errors import InputError

    with pytest.raises(InputError, match="subsystem 2 has domination gains only"):
        export_fmu(dom, tmp_path, controller="proposed")


def test_files_are_written_atomically(tmp_path, monkeypatch):
    """A failing write leaves the previous FMU in place and no stray file."""
    path = export_fmu("example2", tmp_path, binary=False).path
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(fmu_package.zipfile.ZipFile, "writestr", boom)
    with pytest.raises(OSError):
        export_fmu("example2", tmp_path, controller="nonadaptive", binary=False)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["example2.fmu"]


def test_shutil_is_only_used_to_find_a_compiler():
    assert fmu_package.find_compiler() == next(
        (c for c in fmu_package.COMPILERS if shutil.which(c)), None
    )


@needs_cc
def test_example_script_runs(tmp_path):
    import sys

    script = _root() / "examples" / "fmu_export.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--horizon", "1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("FMPy validation problems: []") == 2
    diffs = [float(line.rsplit("=", 1)[1]) for line in proc.stdout.splitlines() if "max |" in line]
    assert len(diffs) == 5 and max(diffs) < 1e-6
