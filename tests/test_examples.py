"""The user-facing examples in examples/ run as documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from resilient_dsc import load_scenario, simulate

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_user_scenario_loads_and_stabilises_under_the_proposed_law():
    s = load_scenario(EXAMPLES / "coupled_oscillators.toml")
    assert s.orders == (2, 3)
    r = simulate(s, backend="reference", horizon=8.0)
    assert r.ok and max(row["ultimate_bound"] for row in r.summary()) < 0.02


def test_quickstart_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "quickstart.py"), "--horizon", "2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "proposed" in proc.stdout and (tmp_path / "states_2.png").exists()
