"""The compiled multistep integrator LSODA (sim/_fast/multistep_src.py).

A port of the LSODA SciPy runs (Adams orders 1..12 / BDF orders 1..5, switching by the
stiffness estimate), so it is checked against ``backend="reference", method="LSODA"``: the
same step sequence up to rounding (on Example 2 the first 158 steps agree to 1e-14, through
two method switches and four Jacobians; later the LU's rounding differs from LAPACK's), so
RHS counts within a few per cent and errors against a tight DOP853 run of the same size.

The default tests share one small plant (that of tests/data/diverging.toml: the failing gain
and a stable one are the same compiled module); the shipped examples and the user scenario
are ``slow`` (each new plant and method compiles for about a minute).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from resilient_dsc import simulate, simulate_batch
from resilient_dsc.cli import main as cli
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.sim._fast.codegen import psi_groups, tables
from resilient_dsc.sim._fast.sparsity import jacobian_colouring
from resilient_dsc.sim._fast.system import layout
from resilient_dsc.sim.simulate import resolve_gains

DATA = Path(__file__).resolve().parents[1] / "data"
ROOT = Path(__file__).resolve().parents[2]
LSODA = {"backend": "compiled", "method": "LSODA"}
TOL = {"rtol": 1e-6, "atol": 1e-9}
TIGHT = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-13}


def plant_states(result) -> list[str]:
    return [n for n in result.names if re.fullmatch(r"x\d+_\d+", n)]


def max_diff(a, b, names, t_from: float = 0.0) -> float:
    assert np.array_equal(a.t, b.t)
    keep = a.t >= t_from
    return max(float(np.max(np.abs(a[n][keep] - b[n][keep]))) for n in names)


def colours(scenario) -> tuple[int, int]:
    """``(states, colours)`` of the loop's coloured finite-difference Jacobian."""
    lay = layout(scenario.plant, resolve_gains(scenario, None))
    jac = jacobian_colouring(tables(psi_groups(scenario.plant)), lay.sysint, lay.n_states)
    return lay.n_states, jac.n_colours


def agreement(scenario, t_from: float = 0.0, tight_backend: str = "reference", **kw) -> dict:
    """Compiled LSODA, SciPy's LSODA and a tight DOP853 run at rtol 1e-6 / atol 1e-9: the RHS
    calls and each one's plant-state error against the tight run (printed: ``pytest -s``).

    SciPy's LSODA spends ``n`` calls per Jacobian, ours one per colour (the same matrix):
    ``nfev_scipy_coloured`` is SciPy's count less ``jacobians * (n - colours)`` with our
    Jacobian count (SciPy does not report its own), what SciPy would spend coloured."""
    ours = simulate(scenario, **LSODA, **TOL, **kw)
    scipy = simulate(scenario, backend="reference", method="LSODA", **TOL, **kw)
    tight = simulate(scenario, backend=tight_backend, **TIGHT, **kw)
    names = plant_states(tight)
    n, n_col = colours(scenario)
    out = {
        "nfev": ours.stats["nfev"],
        "nfev_scipy": scipy.stats["nfev"],
        "nfev_scipy_coloured": scipy.stats["nfev"] - ours.stats["jacobians"] * (n - n_col),
        "jacobians": ours.stats["jacobians"],
        "steps": ours.stats["steps"],
        "steps_scipy": scipy.stats["steps"],
        "error": max_diff(ours, tight, names, t_from),
        "error_scipy": max_diff(scipy, tight, names, t_from),
        "status": (ours.status, scipy.status),
    }
    print(f"\n{scenario.name}: {out}")
    return out


def assert_agrees(a: dict, calls: float = 0.1, factor: float = 3.0) -> None:
    assert a["status"] == ("ok", "ok")
    assert abs(a["steps"] - a["steps_scipy"]) <= calls * a["steps_scipy"]
    assert abs(a["nfev"] - a["nfev_scipy_coloured"]) <= calls * a["nfev_scipy"]
    # same method, same tolerance: errors of the same size (rounding moves the steps)
    assert a["error"] <= factor * a["error_scipy"] + 1e-9
    assert a["error_scipy"] <= factor * a["error"] + 1e-9


# ----------------------------------------------------------------------------- the small plant
def small(L1: float):
    """tests/data/diverging.toml with subsystem 1's gain ``L1`` (0.2 there: diverges)."""
    data = tomllib.loads((DATA / "diverging.toml").read_text())
    data["subsystems"][0]["controller"]["L"] = L1
    data["name"] = f"small-L{L1:g}"
    return scenario_from_dict(data)


@pytest.fixture(scope="module")
def stable():
    return small(20.0)


@pytest.mark.parametrize("max_step", [math.inf, 0.05])
def test_small_plant_agrees_with_scipy_lsoda(stable, max_step):
    """Measured: the same 349 steps as SciPy's LSODA (error 5.6e-7) and exactly SciPy's 714
    calls less the colouring's savings (681: 11 Jacobians, 8 states in 5 colours)."""
    a = agreement(stable, horizon=10.0, max_step=max_step)
    assert_agrees(a, calls=0.02)
    if a["steps"] == a["steps_scipy"]:
        assert a["nfev"] == a["nfev_scipy_coloured"]
    assert a["error"] < 1e-5


def test_divergence_report_has_the_shape_of_every_method():
    sc = load_scenario(DATA / "diverging.toml")
    ours = simulate(sc, **LSODA, **TOL)
    ref = simulate(sc, backend="reference", method="LSODA", **TOL)
    assert ours.status == ref.status == "diverged"
    assert (ours.failure["subsystem"], ours.failure["signal"]) == (
        ref.failure["subsystem"],
        ref.failure["signal"],
    )
    assert ours.failure["time"] == pytest.approx(ref.failure["time"], rel=0.02)
    assert abs(ours.failure["value"]) > 1e6
    assert ours.t[-1] == pytest.approx(ours.failure["time"])  # partial trajectory + failure row
    head = f"diverged: subsystem {ref.failure['subsystem']}, signal {ref.failure['signal']}"
    assert ours.message.startswith(head)
    assert "exceeded the divergence bound 1e+06" in ours.message


def test_split_run_is_identical_to_one_call(stable):
    """The carry holds the Nordsieck array, the LU and every LSODA scalar: progress pieces
    take exactly the steps of one call."""
    calls = []
    whole = simulate(stable, **LSODA, **TOL)
    split = simulate(stable, **LSODA, **TOL, progress=lambda t, T, n: calls.append(t))
    assert len(calls) > 1
    for k in ("nfev", "steps", "rejected", "status"):
        assert split.stats[k] == whole.stats[k], k
    assert max_diff(split, whole, split.names) == 0.0


def test_budget_counts_the_jacobian_columns(stable):
    run = simulate(stable, **LSODA, **TOL, max_nfev=200)
    assert run.status == "failed" and "max_nfev = 200" in run.message
    assert run.stats["nfev"] > 200


def test_overflow_is_nonfinite_where_scipy_says():
    """The failing gain with no divergence bound: the state overflows after ~224 s; the first
    non-finite derivative (a stage or a Jacobian column) ends the run, as on the reference."""
    kw = {**TOL, "horizon": 600.0, "output_step": 1.0, "divergence_bound": 1e308}
    ours = simulate(small(0.2), **LSODA, **kw)
    ref = simulate(small(0.2), backend="reference", method="LSODA", **kw)
    assert ours.status == ref.status == "nonfinite"
    assert ours.failure["signal"] == ref.failure["signal"]
    assert ours.failure["time"] == pytest.approx(ref.failure["time"], rel=1e-6)
    assert ours.stats["nfev"] == pytest.approx(ref.stats["nfev"], rel=0.05)
    assert ours.message.split(" at t = ")[0] == ref.message.split(" at t = ")[0]


def test_saturated_device_loop_runs_lsoda(stable):
    """The continuous real loop (actuator limit) dispatches to LSODA like simulate."""
    ours = simulate(stable, **LSODA, **TOL, horizon=5.0, u_max=20.0)
    ref = simulate(stable, backend="reference", method="LSODA", **TOL, horizon=5.0, u_max=20.0)
    assert ours.status == ref.status == "ok" and ours.stats["method"] == "LSODA"
    assert max(float(np.max(np.abs(ours["u1"]))), float(np.max(np.abs(ref["u1"])))) <= 20.0
    assert max_diff(ours, ref, plant_states(ref)) < 1e-4


def test_cli_runs_the_compiled_lsoda(tmp_path):
    args = ["run", str(DATA / "diverging.toml"), "--method", "LSODA", "--backend", "compiled"]
    cli([*args, "--rtol", "1e-6", "--atol", "1e-9", "--no-plots", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert summary["stats"]["method"] == "LSODA" and summary["stats"]["backend"] == "compiled"


# ----------------------------------------------------------------------------- shipped examples
@pytest.mark.slow
def test_example2_agrees_with_scipy_lsoda():
    """Measured: compiled 1,884 calls / error 2.6e-7, SciPy 1,809 / 2.6e-7 (T = 8 s)."""
    a = agreement(load_scenario("example2"), 0.5, "compiled", horizon=8.0)
    assert_agrees(a)
    assert a["nfev"] < 3000  # RK45 at the same tolerance: 6,938


@pytest.mark.slow
def test_example1_agrees_with_scipy_lsoda():
    """Example 1's error is set by its early transient (measured from t = 5 s: compiled
    363,485 calls / 1.4e-5, SciPy 371,545 / 5.3e-6): a looser factor."""
    a = agreement(load_scenario("example1"), 5.0, "compiled", horizon=8.0)
    assert_agrees(a, calls=0.25, factor=10.0)


@pytest.mark.slow
def test_user_scenario_agrees_with_scipy_lsoda():
    a = agreement(load_scenario(ROOT / "examples" / "coupled_oscillators.toml"), horizon=15.0)
    assert_agrees(a)


@pytest.mark.slow
def test_batch_kernel_runs_lsoda_as_simulate():
    sc = load_scenario("example2")
    runs = simulate_batch(sc, [{}, {"x0_scale": 0.5}], method="LSODA", **TOL)
    one = simulate(sc, **LSODA, **TOL)
    assert runs[0]["status"] == runs[1]["status"] == "ok"
    assert runs[0]["stats"]["nfev"] == one.stats["nfev"]
    assert runs[0]["stats"]["steps"] == one.stats["steps"]
    sub = one.summary()[0]
    assert math.isclose(runs[0]["subsystems"][0]["iae_x1"], sub["iae_x1"], rel_tol=1e-12)


def test_stats_report_jacobians_and_switches():
    """``result.stats`` of an LSODA run names its Jacobians and method switches (the carry
    slots the Python side reads are the engine's own)."""
    from resilient_dsc.sim._fast.modules import engine_module
    from resilient_dsc.sim._fast.multistep import CARRY_JACOBIANS, CARRY_SWITCHES

    mod = engine_module()
    assert (mod.L_NJE, mod.L_NSWITCH) == (CARRY_JACOBIANS, CARRY_SWITCHES)
    r = simulate("example2", backend="compiled", method="LSODA", horizon=4.0, rtol=1e-6, atol=1e-9)
    assert r.ok and r.stats["jacobians"] >= 1 and r.stats["switches"] >= 1
    # each Jacobian: one call per colour (8 for Example 2's 18 states) + the predicted point
    assert r.stats["nfev"] > r.stats["jacobians"] * (colours(load_scenario("example2"))[1] + 1)
