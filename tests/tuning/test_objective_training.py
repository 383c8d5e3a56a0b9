"""Risk measures, constraints, and the training / validation draws."""

from __future__ import annotations

import math

import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.tuning import load_tune_spec
from resilient_dsc.tuning.objective import constraints, objectives, risk, run_metrics
from resilient_dsc.tuning.training import (
    check_disjoint,
    training_draws,
    validation_draws,
    variation,
)

from .helpers import write_spec


def test_risk_measures():
    v = [1.0, 2.0, 3.0, 10.0]
    assert risk(v, "worst") == 10.0
    assert risk(v, "mean") == 4.0
    assert risk(v, "cvar", 0.75) == 10.0  # the worst quarter: one run
    assert risk(v, "cvar", 0.5) == 6.5  # the worst half
    assert risk([1.0, math.inf], "worst") == 1e6  # an unfinished run is the penalty


def _run(status="ok", ub=0.01, u=5.0, iae=0.3, st=2.0):
    sub = {"ultimate_bound": ub, "max_abs_u": u, "iae_x1": iae, "settling_time": st}
    return {"status": status, "subsystems": [sub, {**sub, "max_abs_u": u / 2}]}


def test_run_metrics_and_constraints(tmp_path):
    spec = load_tune_spec(write_spec(tmp_path))
    rows = [run_metrics(_run(), 6.0, 0.05), run_metrics(_run(u=8.0), 6.0, 0.05)]
    assert rows[0]["status"] == "stable" and rows[1]["max_abs_u"] == 8.0
    assert objectives(rows, spec) == [pytest.approx(8.0 + 10 * 0.3)]
    (c,) = constraints(rows, spec)
    assert c == pytest.approx(math.log10(0.01 / 0.05)) and c < 0  # feasible
    rows.append(run_metrics(_run(ub=0.2), 6.0, 0.05))  # unstable
    rows.append(run_metrics(_run(status="diverged"), 6.0, 0.05))
    assert [r["status"] for r in rows[2:]] == ["unstable", "diverged"]
    assert constraints(rows, spec) == [2.0]  # two runs not stable: infeasible
    unsettled = run_metrics(_run(st=None), 6.0, 0.05)
    assert unsettled["settling_time"] == 6.0


def test_draws_fixed_and_validation_disjoint(tmp_path):
    spec = load_tune_spec(write_spec(tmp_path, samples=16))
    train = training_draws(spec, 3)
    assert train == training_draws(spec, 3)  # common random numbers: the same every time
    assert len(train) == 16 and set(train[0]) == {
        "phi_amplitude",
        "phi_frequency",
        "phi_phase_1",
        "phi_phase_2",
        "phi_phase_3",
        "x0_scale",
    }
    val = validation_draws(spec, 3)
    assert len(val) == 4
    keys = {tuple(sorted(d.items())) for d in train}
    assert not any(tuple(sorted(d.items())) in keys for d in val)
    # no single coordinate is shared either (another seed, continuous distributions)
    assert not {d["phi_frequency"] for d in train} & {d["phi_frequency"] for d in val}
    with pytest.raises(InputError, match="validation.seed: 1 validation profile"):
        check_disjoint(train, [train[3]], "spec.toml")
    var = variation(train[0], 3)
    assert var["phi_sine"]["phase"] == [train[0][f"phi_phase_{i}"] for i in (1, 2, 3)]
    assert var["x0_scale"] == train[0]["x0_scale"]
    for d in train + val:
        assert 0.0 <= d["phi_amplitude"] <= 0.6 and 0.5 <= d["phi_frequency"] <= 20.0
