"""The shorthands are formulas: ``stable_bound = b`` <=> ``always[T-5:T](abs(x_i1) < b)`` for
every i, ``max_abs_u = c`` <=> ``always(abs(u_i) <= c)``; the compiled batch's metrics, the
trajectory and the formula agree; ``simulate(requirement=)`` and ``run --requirement``."""

from __future__ import annotations

import json
import math

import pytest

from resilient_dsc import simulate
from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError
from resilient_dsc.requirements import parse_requirement, robustness_batch, shorthand
from resilient_dsc.tuning.objective import run_metrics

SOLVER = dict(rtol=1e-6, atol=1e-9, method="RK45")
H = 8.0  #: a short horizon keeps these runs cheap


@pytest.fixture(scope="module")
def run():
    return simulate("example2", horizon=H, backend="compiled", **SOLVER)


def test_shorthand_equals_its_formula_on_a_run(run):
    subs = run.summary()
    ub = [s["ultimate_bound"] for s in subs]
    mu = [s["max_abs_u"] for s in subs]
    for b in (0.9 * max(ub), max(ub), 1.1 * max(ub), 0.5):
        short = shorthand(3, b)
        written = parse_requirement(
            " and ".join(f"always[T-5:T](abs(x{i}_1) < {b!r})" for i in (1, 2, 3))
        )
        rho = short.of_result(run)
        assert rho == b - max(ub)  # exact: b - max|x| = min(b - |x|)
        assert written.of_result(run) == rho
        assert short.of_metrics(subs) == pytest.approx(rho, abs=1e-12)
        assert short.from_metrics and written.from_metrics
        row = run_metrics({"status": "ok", "subsystems": subs}, H, b)
        if rho != 0:
            assert (row["status"] == "stable") == (rho >= 0)
    for c in (0.9 * max(mu), 1.1 * max(mu)):
        r = shorthand(3, None, c)
        assert r.of_result(run) == pytest.approx(c - max(mu), abs=1e-12)
        assert (r.of_result(run) >= 0) == (max(mu) <= c)


def test_fragments_and_trajectories_agree_in_a_batch():
    variations = [{}, {"phi_amplitude": 1.5}, {"x0_scale": 0.5}]
    b = 1e-3
    fast = shorthand(3, b)
    slow = parse_requirement(  # the same number, but not a fragment: needs the trajectory
        " and ".join(f"always[T-5:T](abs(x{i}_1) + 0 < {b})" for i in (1, 2, 3))
    )
    assert fast.from_metrics and not slow.from_metrics
    a = robustness_batch("example2", variations, fast, horizon=H, **SOLVER)
    t = robustness_batch("example2", variations, slow, horizon=H, **SOLVER)
    for ra, rt in zip(a, t, strict=True):
        assert "result" not in rt
        assert ra["robustness"] == pytest.approx(rt["robustness"], rel=1e-9, abs=1e-14)
        ub = max(s["ultimate_bound"] for s in ra["subsystems"])
        assert ra["robustness"] == pytest.approx(b - ub, abs=1e-15)


def test_formula_signal_check_and_unfinished_runs(run):
    with pytest.raises(InputError, match="no signal 'nubar1_2'"):
        robustness_batch(
            "example2", [{}], parse_requirement("always(nubar1_2 < 1)"), controller="domination"
        )
    req = parse_requirement("always(abs(x1_1) < 10)")
    assert req.of_run({"status": "diverged", "subsystems": run.summary()}) == -math.inf


def test_simulate_with_a_requirement_stores_its_signals(run):
    text = "eventually[0:6](always(abs(x2_1) < 0.05)) and always(abs(u3) < 40)"
    res = simulate(
        "example2", horizon=H, backend="compiled", signals=["x1_1"], requirement=text, **SOLVER
    )
    v = res.info["requirement"]
    assert v["formula"] == text and v["satisfied"] == (v["robustness"] >= 0)
    assert {"x1_1", "x2_1", "u3"} <= set(res.signals)
    assert v["robustness"] == parse_requirement(text).of_result(run)


def test_run_command_exit_codes(tmp_path, capsys):
    base = ["run", "example2", "--horizon", str(H), "--rtol", "1e-6", "--atol", "1e-9"]
    base += ["--method", "RK45", "--no-plots", "--backend", "compiled"]
    ok = "always(abs(u1) < 100)"
    assert cli_main([*base, "--out", str(tmp_path / "a"), "--requirement", ok]) == 0
    data = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert data["requirement"]["satisfied"] is True and data["requirement"]["formula"] == ok
    assert "requirement met" in capsys.readouterr().out
    bad = "always[0:1](abs(x1_1) < 0.1)"
    assert cli_main([*base, "--out", str(tmp_path / "b"), "--requirement", bad]) == 4
    data = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert data["requirement"]["robustness"] == pytest.approx(0.1 - 0.7)  # x1_1(0) = 0.7
    assert "VIOLATED" in capsys.readouterr().out
    code = cli_main([*base, "--out", str(tmp_path / "c"), "--requirement", "always(x9_1 < 1)"])
    err = capsys.readouterr().err
    assert code == 2 and "no signal 'x9_1'" in err and len(err.strip().splitlines()) == 1
