"""Reference path: convergence under tolerance halving, divergence handling, result data."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from resilient_dsc import SimulationFailed, load_scenario, simulate
from resilient_dsc.cli import main as cli
from resilient_dsc.sim import output_grid

DATA = __import__("pathlib").Path(__file__).parents[1] / "data"


def test_tolerance_halving_moves_example2_by_less_than_1e_7():
    """Defaults (DOP853, rtol 1e-11, atol 1e-13) are converged: halving both moves < 1e-7."""
    a = simulate("example2", backend="reference")
    b = simulate("example2", backend="reference", rtol=0.5e-11, atol=0.5e-13)
    assert a.stats["rtol"] == 1e-11 and a.stats["method"] == "DOP853"
    worst = max(np.abs(a[n] - b[n]).max() for n in a.names)
    assert worst < 1e-7


def test_looser_tolerances_do_move_the_result():
    """The halving test above can fail: a coarse run differs measurably."""
    a = simulate("example2", backend="reference", horizon=5.0)
    b = simulate("example2", backend="reference", horizon=5.0, rtol=1e-4, atol=1e-6)
    assert max(np.abs(a[n] - b[n]).max() for n in a.names) > 1e-7


def test_empirical_order_of_the_integrator():
    """Errors fall with tolerance: the reference path is a convergent method (DOP853)."""
    ref = simulate("example2", backend="reference", horizon=3.0, rtol=1e-12, atol=1e-14)
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        r = simulate("example2", backend="reference", horizon=3.0, rtol=rtol, atol=rtol * 1e-2)
        errs.append(max(np.abs(r[n] - ref[n]).max() for n in ("x1_1", "x2_1", "x3_1")))
    assert errs[0] > errs[1] > errs[2]


def test_solver_statistics_are_kept():
    r = simulate("example2", backend="reference", horizon=2.0)
    for key in ("method", "rtol", "atol", "nfev", "steps", "status", "wall_s"):
        assert key in r.stats
    assert r.stats["nfev"] > r.stats["steps"] > 10


def test_divergence_names_subsystem_signal_time_and_keeps_partial_trajectory():
    r = simulate(DATA / "diverging.toml", backend="reference")
    assert r.status == "diverged" and not r.ok
    assert r.failure["subsystem"] == 1
    assert r.failure["signal"].endswith("1_1") or r.failure["signal"].startswith("x1_")
    assert 0 < r.failure["time"] < 20
    assert "subsystem 1" in r.message and "t = " in r.message
    assert r.t[-1] == pytest.approx(r.failure["time"])
    assert r.t.size > 10 and np.isfinite(r["x1_1"]).all()
    with pytest.raises(SimulationFailed, match="subsystem 1"):
        r.raise_for_status()


def test_cli_divergence_exit_code_message_and_partial_csv(tmp_path, capsys):
    args = ["run", str(DATA / "diverging.toml"), "--out", str(tmp_path), "--no-plots"]
    code = cli([*args, "--backend", "reference"])  # no note of the automatic choice
    err = capsys.readouterr().err
    assert code == 3
    assert err.startswith("error: diverged: subsystem 1") and err.count("\n") == 1
    rows = list(csv.reader((tmp_path / "trajectory.csv").open()))
    assert rows[0][0] == "t" and 10 < len(rows) < 2001
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "diverged" and summary["failure"]["subsystem"] == 1


def test_max_nfev_budget_ends_the_run_as_failed():
    r = simulate("example2", backend="reference", max_nfev=500)
    assert r.status == "failed" and "max_nfev" in r.message


def test_csv_column_order(tmp_path):
    r = simulate(DATA / "smooth_n45.toml", backend="reference", horizon=0.02, output_step=0.005)
    path = r.to_csv(tmp_path / "t.csv")
    header = next(csv.reader(path.open()))
    orders = (4, 5, 2)
    expected = ["t"]
    expected += [f"x{i}_{j}" for i, n in enumerate(orders, 1) for j in range(1, n + 1)]
    expected += [f"xhat{i}_{j}" for i, n in enumerate(orders, 1) for j in range(1, n + 1)]
    expected += [f"nubar{i}_{j}" for i, n in enumerate(orders, 1) for j in range(2, n + 1)]
    expected += ["Pihat1", "Pihat2", "Pihat3", "u1", "u2", "u3", "y1", "y2", "y3"]
    expected += ["phi1", "phi2", "phi3"]
    assert header == expected
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], r.t)
    np.testing.assert_array_equal(data[:, header.index("u2")], r["u2"])


def test_summary_metrics_by_hand():
    r = simulate("example2", backend="reference")
    s = r.summary()
    x = np.abs(r["x2_1"])
    tail = r.t >= 15.0
    assert s[1]["ultimate_bound"] == x[tail].max()
    k = np.nonzero(x > 0.02)[0][-1]
    assert s[1]["settling_time"] == pytest.approx(r.t[k + 1])
    assert s[1]["iae_x1"] == pytest.approx(np.sum((x[1:] + x[:-1]) / 2 * np.diff(r.t)))
    assert s[1]["max_abs_u"] == np.abs(r["u2"]).max()
    assert s[1]["final_Pihat"] == r["Pihat2"][-1]
    # y = phi x1 and the signals are consistent
    np.testing.assert_allclose(r["y3"], r["phi3"] * r["x3_1"], rtol=1e-15)


def test_output_grid_includes_the_horizon():
    np.testing.assert_allclose(output_grid(1.0, 0.25), [0, 0.25, 0.5, 0.75, 1.0])
    assert output_grid(1.0, 0.3)[-1] == 1.0
    assert output_grid(20.0, 0.01).size == 2001


def test_bad_run_settings_are_refused():
    with pytest.raises(ValueError, match="horizon"):
        simulate("example2", backend="reference", horizon=0.0)
    with pytest.raises(ValueError, match="output_step"):
        simulate("example2", backend="reference", output_step=30.0)
    with pytest.raises(ValueError, match="method"):
        simulate("example2", backend="reference", method="Euler")


def test_scenario_solver_table_sets_defaults():
    s = load_scenario("example1")
    assert dict(s.solver) == {"method": "DOP853", "rtol": 1e-8, "atol": 1e-10}
    # (Example 1's first 10 ms alone cost ~3e5 RHS calls: |u_1| ~ 500 inside sin(t + u_1^2))
    r = simulate(s, backend="reference", horizon=1e-4, output_step=1e-4)
    assert r.stats["rtol"] == 1e-8 and r.stats["atol"] == 1e-10
    r = simulate(s, backend="reference", horizon=1e-4, output_step=1e-4, rtol=1e-9)
    assert r.stats["rtol"] == 1e-9 and r.stats["atol"] == 1e-10


def test_math_error_in_psi_names_the_signal(tmp_path):
    """log(0) at t = 0 (a math domain error, not a NaN) ends the run with the signal named."""
    path = tmp_path / "nan.toml"
    path.write_text(
        'name = "nan"\nhorizon = 1.0\n[[subsystems]]\nx0 = [0.0, 0.0]\nsensitivity = "1"\n'
        'psi = ["0", "log(x1_1)"]\n[subsystems.controller]\ntype = "domination"\nL = 2.0\n'
    )
    r = simulate(path, backend="reference")
    assert r.status == "nonfinite"
    assert r.failure["subsystem"] == 1 and r.failure["signal"] == "x1_2"
    assert "math domain error" in r.message and r.t.size == 1
