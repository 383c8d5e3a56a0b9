"""Study bookkeeping: stability limits (monotone reading), table, JSON round trip, figures."""

from __future__ import annotations

import math

from resilient_dsc.experiments import realloop_study as st


def _row(sweep, Ts, um, bound, status="ok", ex="example2", c="proposed"):
    return {
        "example": ex,
        "controller": c,
        "sweep": sweep,
        "sample_period": Ts,
        "u_max": um,
        "status": status,
        "message": "",
        "ultimate_bound": bound,
        "ultimate_bounds": [bound],
        "max_abs_u": 1.0,
        "horizon": 20.0,
        "nfev": 1,
        "wall_s": 0.0,
        "domination_L": None,
    }


ROWS = [
    _row("sample_period", None, math.inf, 1e-6),
    _row("sample_period", 0.001, math.inf, 1e-3),
    _row("sample_period", 0.002, math.inf, 0.2),  # too large: stops the monotone reading
    _row("sample_period", 0.005, math.inf, 1e-3),  # an isolated lucky run does not count
    _row("sample_period", 0.01, math.inf, 9.0, status="diverged"),
    _row("u_max", 0.001, math.inf, 1e-3),
    _row("u_max", 0.001, 50.0, 1e-3),
    _row("u_max", 0.001, 5.0, 1.0),
]


def test_stability_limits_read_monotonically():
    (lim,) = st.stability_limits(ROWS)
    assert lim["largest_Ts"] == "1 ms" and lim["smallest_u_max"] == "50"


def test_table_and_json_round_trip(tmp_path):
    path = st.save_rows(ROWS, tmp_path / "rows.json")
    back = st.load_rows(path)
    assert back[0]["u_max"] == math.inf and back[0]["sample_period"] is None
    table = st.study_tables(back)
    assert "| example2 | proposed | 1e-06 | 0.001 | 0.2 | 0.001 | diverged |" in table
    assert "| example2 | proposed | 1 ms | 50 |" in table


def test_sweep_figure_is_written(tmp_path):
    path = st._plot_sweep(ROWS, "sample_period", tmp_path / "f.png")
    assert path.stat().st_size > 10_000
