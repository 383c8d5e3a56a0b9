"""A plant FMU in the loop: the --plant round trip matches the native plant, an FMU the
project did not write runs against its expression twin, batches, failures, refusals."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from resilient_dsc import load_scenario, simulate  # noqa: E402
from resilient_dsc.cli import main as cli  # noqa: E402
from resilient_dsc.errors import InputError  # noqa: E402
from resilient_dsc.sim.batch import simulate_batch  # noqa: E402

TIGHT = dict(backend="reference", method="DOP853", rtol=1e-10, atol=1e-12)


def _pair(folder, fmu_name, native):
    fmu = load_scenario(folder / fmu_name)
    nat = load_scenario(native)
    return fmu, nat


def _worst(a, b, N):
    return max(
        max(np.abs(a[f"y{i}"] - b[f"y{i}"]).max(), np.abs(a[f"u{i}"] - b[f"u{i}"]).max())
        for i in range(1, N + 1)
    )


def test_exported_plant_validates_with_both_interfaces(ex2_dir):
    from fmpy import read_model_description

    path = ex2_dir / "example2_plant.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelExchange is not None and md.coSimulation is not None
    causality = {v.name: v.causality for v in md.modelVariables}
    assert causality["u1"] == "input" and causality["x3_2"] == "output"
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["x1_1"]) == 0.7 and float(start["x2_2"]) == 0.4  # example2's x0


def test_round_trip_continuous_loop_matches_native(ex2_dir):
    fmu, nat = _pair(ex2_dir, "example2_fmu.toml", "example2")
    a = simulate(nat, horizon=1.0, **TIGHT)
    b = simulate(fmu, horizon=1.0, **TIGHT)
    assert a.ok and b.ok, b.message
    assert _worst(a, b, 3) < 1e-6
    assert np.abs(a["x2_2"] - b["x2_2"]).max() < 1e-6  # the FMU's states keep their names


@pytest.mark.parametrize("interface, tol", [("model_exchange", 1e-6), ("co_simulation", 1e-3)])
def test_round_trip_sampled_loop_matches_native(ex2_dir, tmp_path, interface, tol):
    text = (ex2_dir / "example2_fmu.toml").read_text()
    text = text.replace(
        "[plant]\n", f'sample_period = 0.001\n\n[plant]\ninterface = "{interface}"\n'
    )
    shutil.copy(ex2_dir / "example2_plant.fmu", tmp_path)
    (tmp_path / "s.toml").write_text(text)
    fmu = load_scenario(tmp_path / "s.toml")
    a = simulate("example2", horizon=0.5, sample_period=0.001, **TIGHT)
    b = simulate(fmu, horizon=0.5, **TIGHT)
    assert a.ok and b.ok, b.message
    assert _worst(a, b, 3) < tol
    assert b.info["plant"].endswith(f"({interface})")


def test_fmu_built_with_fmpy_matches_its_expression_twin(osc_dir):
    fmu, nat = _pair(osc_dir, "oscillators_fmu.toml", osc_dir / "oscillators.toml")
    a = simulate(nat, horizon=1.0, **TIGHT)
    b = simulate(fmu, horizon=1.0, **TIGHT)
    assert a.ok and b.ok, b.message
    assert _worst(a, b, 2) < 1e-6
    assert np.abs(a["x1_1"] - b["x1_1"]).max() < 1e-6  # x{i}_1 is the output pos_i
    assert "p1" in b and "v2" in b  # the FMU's own state names


def test_start_values_and_x0_scale_reach_the_fmu(osc_dir, tmp_path):
    text = (osc_dir / "oscillators_fmu.toml").read_text()
    text = text.replace(
        'fmu = "oscillators.fmu"\n', 'fmu = "oscillators.fmu"\n[plant.start]\np1 = 0.4\n'
    )
    shutil.copy(osc_dir / "oscillators.fmu", tmp_path)
    (tmp_path / "s.toml").write_text(text)
    sc = load_scenario(tmp_path / "s.toml")
    runs = simulate_batch(
        sc,
        [{}, {"x0_scale": 0.5}],
        horizon=0.2,
        rtol=1e-8,
        atol=1e-10,
        backend="reference",
        return_trajectories=True,
    )
    assert [r["status"] for r in runs] == ["ok", "ok"]
    assert runs[0]["result"]["x1_1"][0] == pytest.approx(0.4)
    assert runs[1]["result"]["x1_1"][0] == pytest.approx(0.2)
    assert runs[1]["result"]["x2_1"][0] == pytest.approx(-0.3)  # not in [plant.start]
    with pytest.raises(InputError, match="x0_scale"):
        simulate_batch(sc, [{"x0": [[0.1, 0.0], [0.2, 0.0]]}], horizon=0.2, backend="reference")


def test_a_failing_fmu_ends_its_run_as_failed_with_its_message(osc_dir, tmp_path):
    text = (osc_dir / "oscillators_fmu.toml").read_text()
    text = text.replace(
        'fmu = "oscillators.fmu"\n', 'fmu = "oscillators.fmu"\n[plant.start]\nfail_time = 0.3\n'
    )
    shutil.copy(osc_dir / "oscillators.fmu", tmp_path)
    (tmp_path / "s.toml").write_text(text)
    sc = load_scenario(tmp_path / "s.toml")
    r = simulate(sc, horizon=1.0, rtol=1e-8, atol=1e-10, backend="reference")
    assert r.status == "failed" and "deliberate failure" in r.message
    assert 0.29 < r.t[-1] <= 0.31 and np.isfinite(r["u1"][:-1]).all()
    r = simulate(sc, horizon=1.0, sample_period=0.01, rtol=1e-8, atol=1e-10)
    assert r.status == "failed" and "deliberate failure" in r.message
    runs = simulate_batch(sc, [{"phi_amplitude": 0.5}, {}], horizon=0.5, backend="reference")
    assert [r["status"] for r in runs] == ["failed", "failed"]
    assert all("deliberate failure" in r["message"] for r in runs)


# ----------------------------------------------------------------------------- refusals
def _write(tmp_path, ex2_dir, plant: str, sub1: str = "", extra: str = "", fmu=True):
    if fmu:
        shutil.copy(ex2_dir / "example2_plant.fmu", tmp_path)
    text = (ex2_dir / "example2_fmu.toml").read_text()
    text = text.replace('[plant]\nfmu = "example2_plant.fmu"', extra + "[plant]\n" + plant, 1)
    text = text.replace("order = 2\n", sub1 or "order = 2\n", 1)
    (tmp_path / "s.toml").write_text(text)
    return tmp_path / "s.toml"


FMU = 'fmu = "example2_plant.fmu"'
BAD = [
    ("missing file", 'fmu = "nothere.fmu"', "", "", "plant.fmu: no such file"),
    ("no fmu key", 'interface = "model_exchange"', "", "", "plant.fmu: missing"),
    ("bad interface", FMU + '\ninterface = "both"', "", "", "plant.interface: must be one of"),
    ("cs without Ts", FMU + '\ninterface = "co_simulation"', "", "", "sample_period: a co_sim"),
    ("no such input", FMU, 'order = 2\ninput = "torque1"\n', "", "subsystems[1].input: "),
    ("input not input", FMU, 'order = 2\ninput = "x1_2"\n', "", "is not an input"),
    ("no such output", FMU, 'order = 2\noutput = "theta1"\n', "", "subsystems[1].output: "),
    ("output not output", FMU, 'order = 2\noutput = "u1"\n', "", "is not an output"),
    ("order missing", FMU, 'input = "u1"\n', "", "subsystems[1].order: missing"),
    ("order 1", FMU, "order = 1\n", "", "subsystems[1].order: must be an integer >= 2"),
    ("psi given", FMU, 'order = 2\npsi = ["0", "0"]\n', "", "subsystems[1].psi: the plant is"),
    ("bad start", FMU + "\n[plant.start]\nnope = 1.0", "", "", "plant.start.nope: "),
    ("start calculated", FMU + '\n[plant.start]\n"der(x1_1)" = 1.0', "", "", "no start value"),
    ("unknown key", FMU + '\nsolver = "cvode"', "", "", "plant.solver: unknown field"),
]


@pytest.mark.parametrize("label, plant, sub1, extra, match", BAD, ids=[b[0] for b in BAD])
def test_bad_plant_input_is_one_line_naming_the_field(
    ex2_dir, tmp_path, label, plant, sub1, extra, match, capsys
):
    path = _write(tmp_path, ex2_dir, plant, sub1, extra)
    with pytest.raises(InputError, match=match.replace("[", r"\[").replace("]", r"\]")) as err:
        load_scenario(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert cli(["run", str(path), "--horizon", "0.1"]) == 2


def test_files_that_are_not_usable_fmus_are_refused(ex2_dir, tmp_path):
    (tmp_path / "junk.fmu").write_text("not a zip")
    path = _write(tmp_path, ex2_dir, 'fmu = "junk.fmu"', fmu=False)
    with pytest.raises(InputError, match=r"plant\.fmu: junk\.fmu is not an FMU"):
        load_scenario(path)
    src = ex2_dir / "example2_plant.fmu"

    def rewrite(name, keep, change=None):
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(tmp_path / name, "w") as zout:
            for item in zin.namelist():
                if keep(item):
                    data = zin.read(item)
                    zout.writestr(item, change(item, data) if change else data)

    rewrite("nobin.fmu", lambda n: not n.startswith("binaries/"))
    with pytest.raises(InputError, match=r"plant\.fmu: nobin\.fmu has no binary for this platform"):
        load_scenario(_write(tmp_path, ex2_dir, 'fmu = "nobin.fmu"', fmu=False))
    rewrite("noxml.fmu", lambda n: n != "modelDescription.xml")
    with pytest.raises(InputError, match=r"no modelDescription\.xml"):
        load_scenario(_write(tmp_path, ex2_dir, 'fmu = "noxml.fmu"', fmu=False))

    def fmi1(item, data):
        return (
            data.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"')
            if item.endswith(".xml")
            else data
        )

    rewrite("v3.fmu", lambda n: True, fmi1)
    with pytest.raises(InputError, match=r"plant\.fmu: v3\.fmu is an FMI 3\.0 FMU"):
        load_scenario(_write(tmp_path, ex2_dir, 'fmu = "v3.fmu"', fmu=False))

    def me_only(item, data):
        if not item.endswith(".xml"):
            return data
        text = data.decode()
        a, b = text.index("<CoSimulation"), text.index("</CoSimulation>") + len("</CoSimulation>")
        return (text[:a] + text[b:]).encode()

    rewrite("me.fmu", lambda n: True, me_only)
    with pytest.raises(InputError, match=r"plant\.interface: me\.fmu has no co_simulation"):
        load_scenario(
            _write(
                tmp_path,
                ex2_dir,
                'fmu = "me.fmu"\ninterface = "co_simulation"',
                fmu=False,
                extra="sample_period = 0.001\n",
            )
        )


def test_expression_only_paths_say_the_plant_is_an_fmu(ex2_dir, tmp_path):
    sc = load_scenario(ex2_dir / "example2_fmu.toml")
    with pytest.raises(InputError, match="plant: the plant is the FMU example2_plant.fmu"):
        sc.plant  # noqa: B018
    assert (
        cli(["export-fmu", str(ex2_dir / "example2_fmu.toml"), "--plant", "--out", str(tmp_path)])
        == 2
    )
    assert cli(["export-fmu", str(ex2_dir / "example2_fmu.toml"), "--out", str(tmp_path)]) == 2
    path = ex2_dir / "example2_fmu.toml"
    assert cli(["export-fmu", str(path), "--subsystem", "1", "--out", str(tmp_path)]) == 0


@pytest.mark.slow
def test_compiled_whole_run_matches_the_reference_and_reports_fmu_failures(osc_dir, tmp_path):
    """The one-call compiled RK45 run (first call compiles, then cached) against the Python
    right-hand side on SciPy's RK45: the same steps, the same numbers to rounding."""
    sc = load_scenario(osc_dir / "oscillators_fmu.toml")
    kw = dict(method="RK45", rtol=1e-8, atol=1e-10, horizon=2.0)
    a = simulate(sc, backend="reference", **kw)
    b = simulate(sc, backend="compiled", **kw)
    assert a.ok and b.ok and b.stats["backend"] == "compiled"
    assert a.stats["nfev"] == b.stats["nfev"]
    assert _worst(a, b, 2) < 1e-9
    text = (osc_dir / "oscillators_fmu.toml").read_text()
    start = 'fmu = "oscillators.fmu"\n[plant.start]\nfail_time = 0.3\n'
    text = text.replace('fmu = "oscillators.fmu"\n', start)
    shutil.copy(osc_dir / "oscillators.fmu", tmp_path)
    (tmp_path / "s.toml").write_text(text)
    r = simulate(load_scenario(tmp_path / "s.toml"), backend="compiled", **kw)
    assert r.status == "failed" and "deliberate failure" in r.message
    assert 0.29 < r.t[-1] <= 0.31


@pytest.mark.slow
def test_example_script_runs_the_round_trip(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[2] / "examples" / "fmu_plant.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--horizon", "1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("FMU plant ok") == 2


@pytest.mark.slow
def test_two_worker_sweep_and_falsify_run_on_a_plant_fmu(ex2_dir, tmp_path):
    """Each Dask worker loads the FMU itself; falsify's worst case is written with [plant]."""
    pytest.importorskip("dask.distributed")
    shutil.copy(ex2_dir / "example2_plant.fmu", tmp_path)
    shutil.copy(ex2_dir / "example2_fmu.toml", tmp_path)
    (tmp_path / "sweep.toml").write_text(
        'scenario = "example2_fmu.toml"\ncontrollers = ["proposed"]\nhorizon = 6.0\n'
        "stable_bound = 0.5\nrtol = 1e-6\natol = 1e-9\n[grid]\n"
        "phi_amplitude = {values = [0.0, 0.5]}\nphi_frequency = {values = [1.0, 5.0]}\n"
    )
    out = tmp_path / "sweep"
    args = ["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--workers", "2"]
    assert cli([*args, "--no-plots", "--quiet"]) == 0
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 4 and all(r["status"] in ("stable", "unstable") for r in rows)
    (tmp_path / "falsify.toml").write_text(
        'name = "f"\nscenario = "example2_fmu.toml"\ncontroller = "proposed"\nhorizon = 6.0\n'
        'trials = 4\nseed = 1\nsampler = "random"\nbatch = 2\nrtol = 1e-6\natol = 1e-9\n'
        "[uncertainty]\nphi_amplitude = {uniform = [0.0, 0.9]}\n"
        "phi_frequency = {loguniform = [0.2, 20.0]}\n[violation]\nstable_bound = 0.1\n"
    )
    code = cli(["falsify", str(tmp_path / "falsify.toml"), "--out", str(tmp_path / "f")])
    assert code in (0, 4)
    worst = load_scenario(tmp_path / "f" / "worst.toml")
    assert worst.plant_fmu is not None and worst.plant_fmu.name == "example2_plant.fmu"


def test_check_says_a2_needs_expressions_and_checks_the_rest(ex2_dir, capsys):
    cli(["check", str(ex2_dir / "example2_fmu.toml"), "--u-max", "30"])
    out = capsys.readouterr().out
    assert "A2 is not evaluable: the plant is the FMU example2_plant.fmu" in out
    assert "D > 4*omega1" in out and "A_s Hurwitz" in out and "A3: phi_1 in" in out
