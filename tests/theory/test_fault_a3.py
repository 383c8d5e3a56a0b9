"""A3 of a faulted sensitivity (real-loop faults, reported by the design check)."""

from __future__ import annotations

import json

import pytest
from _fixtures import PROPOSED_N2

from resilient_dsc import check, load_scenario
from resilient_dsc.cli import main as cli

BASE = (
    """
name = "faulty"
horizon = 10.0
[[subsystems]]
x0 = [0.5, 0.0]
sensitivity = "1 + 0.2*sin(t)"
psi = ["0", "0.5*sin(x1_1)"]
"""
    + PROPOSED_N2
    + """k = [0.0, 0.5]
[subsystems.fault]
type = "step"
time = 5.0
value = 0.4
"""
)


def scenario(tmp_path, extra: str):
    path = tmp_path / "f.toml"
    path.write_text(BASE + extra)
    return path


def test_smoothed_step_fault_has_finite_a3_bounds(tmp_path):
    report = check(load_scenario(scenario(tmp_path, "width = 0.1\n")), samples=256, u_max=20.0)
    f = report.subsystems[0].a3.fault
    assert f["type"] == "StepFault" and f["a3_holds"]
    assert f["phi_lo"] == pytest.approx(0.4 * 0.8)  # h_lo * min phi0
    assert f["phi_hi"] == pytest.approx(1.2)
    # product rule: max|dh| phi0_hi + max|h| dphi0_hi = (0.6/0.1) * 1.2 + 1 * 0.2
    assert f["dphi_hi"] == pytest.approx(7.4, rel=1e-3)
    assert report.subsystems[0].a3.holds


def test_ideal_jump_violates_a3_and_the_json_stays_valid(tmp_path, capsys):
    path = scenario(tmp_path, "")
    report = check(load_scenario(path), samples=256, u_max=20.0)
    assert not report.subsystems[0].a3.holds and not report.all_hold
    assert cli(["check", str(path), "--json", "--u-max", "20", "--samples", "256"]) == 0
    data = json.loads(capsys.readouterr().out, parse_constant=_refuse)  # strict JSON
    assert data["subsystems"][0]["a3_holds"] is False
    assert data["subsystems"][0]["a3_fault"]["dphi_hi"] == "inf"  # the jump: |dphi/dt| = inf


def _refuse(name: str):
    raise AssertionError(f"non-standard JSON constant {name}")


def test_suggest_refuses_to_drop_real_loop_keys(tmp_path, capsys):
    path = scenario(tmp_path, "width = 0.1\n")
    out = tmp_path / "suggested.toml"
    code = cli(["check", str(path), "--u-max", "20", "--samples", "256", "--suggest", str(out)])
    assert code == 2 and not out.exists()
    assert "real-loop keys" in capsys.readouterr().err
