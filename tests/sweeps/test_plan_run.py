"""Runs of a sweep: stable ids, reproducible draws, the scenario each run simulates, metrics."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from resilient_dsc import load_scenario, simulate
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios.schema import load_toml
from resilient_dsc.sim import choose_domination_L
from resilient_dsc.sweeps.plan import expand_runs, make_plan, run_id
from resilient_dsc.sweeps.run import aggregate, classify, run_one, run_scenario
from resilient_dsc.sweeps.spec import load_spec, spec_from_dict

from .helpers import write_spec


def test_run_ids_are_stable_and_draws_reproducible(tmp_path):
    spec = load_spec(write_spec(tmp_path))
    a, b = expand_runs(spec, 3), expand_runs(spec, 3)
    assert a == b and len(a) == 8
    assert len({p.run_id for p in a}) == 8
    # the id is the hash of the values alone (independent of order and sample index)
    p = a[5]
    assert p.run_id == run_id(dict(reversed(p.values)))
    assert all(len(p.run_id) == 16 for p in a)
    # common random numbers: sample s has the same draws at every grid point
    draws = {(q.sample, q.get("x0_scale"), q.get("phi_phase_2")) for q in a}
    assert len(draws) == 2
    # independent computation of the draws: default_rng(7), sample by sample: x0_scale, then
    # phi_phase_1..3
    rng = np.random.default_rng(7)
    x0, ph = [], []
    for _ in range(2):
        x0.append(rng.uniform(0.5, 1.5))
        ph.append(list(rng.uniform(0.0, 2 * np.pi, size=3)))
    for q in a:
        assert q.get("x0_scale") == x0[q.sample]
        assert [q.get(f"phi_phase_{i}") for i in (1, 2, 3)] == ph[q.sample]
    # more samples keep the earlier ones (and their ids): a resume only runs the new ones
    more = {p.run_id for p in expand_runs(replace(spec, samples=5), 3)}
    assert {p.run_id for p in a} < more and len(more) == 20
    # another seed gives other draws, hence other ids
    other = replace(spec, seed=8)
    assert {p.run_id for p in expand_runs(other, 3)}.isdisjoint({p.run_id for p in a})


def test_columns_order(tmp_path):
    plan = make_plan(load_spec(write_spec(tmp_path)))
    assert plan.axis_columns == (
        "phi_amplitude",
        "phi_frequency",
        "x0_scale",
        "phi_phase_1",
        "phi_phase_2",
        "phi_phase_3",
    )
    assert plan.n_units == 24
    assert plan.settings.domination_L == choose_domination_L(load_scenario("example2"))


def test_run_scenario_replaces_phi_x0_and_gains():
    data = {
        "scenario": "example2",
        "controllers": ["proposed", "domination"],
        "stable_bound": 0.1,
        "grid": {
            "phi_amplitude": {"values": [0.4]},
            "phi_frequency": {"values": [3.0]},
            "x0_scale": {"values": [2.0]},
            "gain.alpha[2]": {"values": [2.5]},
            "gain.D": {"values": [3.0]},
            "gain.L": {"values": [4.0]},
        },
    }
    plan = make_plan(spec_from_dict(data))
    (point,) = plan.runs
    base = load_scenario("example2")
    s = run_scenario(base, point, "proposed", plan.settings)
    for t in (0.0, 0.3, 1.7):
        phi, dphi = s.plant.phi(t)
        np.testing.assert_allclose(phi, 1 + 0.4 * np.sin(3.0 * t), rtol=0, atol=1e-15)
        np.testing.assert_allclose(dphi, 1.2 * np.cos(3.0 * t), rtol=0, atol=1e-14)
    for sub, own in zip(s.subsystems, base.subsystems, strict=True):
        assert sub.model.x0 == tuple(2.0 * v for v in own.model.x0)
        assert sub.controller.alpha == (own.controller.alpha[0], 2.5)
        assert sub.controller.D == 3.0 and sub.controller.adaptive
    d = run_scenario(base, point, "domination", plan.settings)
    assert all(
        sub.controller.kind == "domination" and sub.controller.L == 4.0 for sub in d.subsystems
    )
    n = run_scenario(base, point, "nonadaptive", plan.settings)
    assert all(not sub.controller.adaptive for sub in n.subsystems)


def test_run_one_matches_an_independently_written_scenario(tmp_path):
    """The row of one run equals the metrics of the same run written as a scenario file."""
    data = {
        "scenario": "example2",
        "controllers": ["proposed"],
        "stable_bound": 0.05,
        "horizon": 2.0,
        "output_step": 0.05,
        "backend": "reference",
        "rtol": 1e-7,
        "atol": 1e-9,
        "grid": {
            "phi_amplitude": {"values": [0.5]},
            "phi_frequency": {"values": [2.0]},
            "phi_phase": {"values": [0.25]},
            "x0_scale": {"values": [0.5]},
        },
    }
    plan = make_plan(spec_from_dict(data))
    (point,) = plan.runs
    row = run_one(plan.base, point, "proposed", plan.settings)
    # the same run by hand: edit the shipped TOML text
    from resilient_dsc.scenarios.registry import shipped_path

    text = shipped_path("example2").read_text()
    for old in (
        '"1 + 0.44*(sin(3*t) + sin(t))"',
        '"1 + 0.31*(cos(3*t) + cos(t))"',
        '"1 + 0.57*sin(t)"',
    ):
        text = text.replace(old, '"1 + 0.5*sin(2*t + 0.25)"')
    text = (
        text.replace("x0 = [0.7, 0.0]", "x0 = [0.35, 0.0]")
        .replace("x0 = [0.5, 0.4]", "x0 = [0.25, 0.2]")
        .replace("x0 = [0.8, 0.3]", "x0 = [0.4, 0.15]")
    )
    path = tmp_path / "by_hand.toml"
    path.write_text(text)
    res = simulate(
        load_toml(path),
        controller="proposed",
        horizon=2.0,
        output_step=0.05,
        rtol=1e-7,
        atol=1e-9,
        backend="reference",  # the spec's backend (simulate's default is now automatic)
    )
    summ = res.summary()
    assert row["status"] == (
        "stable" if max(s["ultimate_bound"] for s in summ) < 0.05 else "unstable"
    )
    assert row["ultimate_bound"] == max(s["ultimate_bound"] for s in summ)
    assert row["iae_x1"] == pytest.approx(sum(s["iae_x1"] for s in summ), rel=1e-15)
    assert row["max_abs_u"] == max(s["max_abs_u"] for s in summ)
    assert row["final_Pihat_max"] == max(s["final_Pihat"] for s in summ)
    assert row["run_id"] == point.run_id and row["controller"] == "proposed"
    assert row["phi_phase_3"] == 0.25 and row["x0_scale"] == 0.5


def test_aggregate_and_classify():
    summ = [
        {
            "ultimate_bound": 0.1,
            "settling_time": 2.0,
            "iae_x1": 1.0,
            "max_abs_u": 5.0,
            "final_Pihat": 0.5,
        },
        {
            "ultimate_bound": 0.3,
            "settling_time": 4.0,
            "iae_x1": 2.5,
            "max_abs_u": 3.0,
            "final_Pihat": 0.7,
        },
    ]
    m = aggregate(summ)
    assert m == {
        "ultimate_bound": 0.3,
        "settling_time": 4.0,
        "max_abs_u": 5.0,
        "iae_x1": 3.5,
        "final_Pihat_max": 0.7,
    }
    summ[0]["settling_time"] = None
    summ[0]["final_Pihat"] = summ[1]["final_Pihat"] = None
    m = aggregate(summ)
    assert m["settling_time"] is None and m["final_Pihat_max"] is None
    assert classify("ok", 0.01, 0.05) == "stable"
    assert classify("ok", 0.05, 0.05) == "unstable"
    assert classify("diverged", math.nan, 0.05) == "diverged"
    assert classify("nonfinite", 1.0, 0.05) == "diverged"
    assert classify("failed", 1.0, 0.05) == "failed"


def test_diverging_and_failing_runs_are_rows_not_exceptions():
    data = {
        "scenario": "example2",
        "controllers": ["proposed"],
        "stable_bound": 0.05,
        "horizon": 2.0,
        "output_step": 0.05,
        "backend": "reference",
        "divergence_bound": 0.5,
        "grid": {"phi_amplitude": {"values": [0.5]}, "phi_frequency": {"values": [2.0]}},
    }
    plan = make_plan(spec_from_dict(data))
    row = run_one(plan.base, plan.runs[0], "proposed", plan.settings)
    assert row["status"] == "diverged" and "diverged" in row["message"]
    broken = replace(plan.settings, backend="no-such-backend")
    row = run_one(plan.base, plan.runs[0], "proposed", broken)
    assert row["status"] == "failed" and "backend must be one of" in row["message"]
    assert row["ultimate_bound"] is None


def test_bad_gain_values_are_refused_before_running():
    data = {
        "scenario": "example2",
        "controllers": ["proposed"],
        "stable_bound": 0.05,
        "grid": {
            "phi_amplitude": {"values": [0.5]},
            "phi_frequency": {"values": [2.0]},
            "gain.b[3]": {"values": [1.0]},
        },
    }
    with pytest.raises(InputError, match=r"gain\.b\[3\]: proposed with gain\.b\[3\] = 1.*only 2"):
        make_plan(spec_from_dict(data))
    data["grid"].pop("gain.b[3]")
    data["grid"]["gain.D"] = {"values": [0.5]}
    with pytest.raises(InputError, match=r"gain\.D: proposed with gain\.D = 0\.5: D: must be >= 1"):
        make_plan(spec_from_dict(data))
    data["grid"].pop("gain.D")
    data["grid"]["gain.b"] = {"values": [5.0]}  # b = (5, 5): s^2 + 5 s + 5 is Hurwitz
    assert make_plan(spec_from_dict(data)).runs


def test_backend_auto_falls_back_to_reference_without_the_compiled_module(tmp_path, monkeypatch):
    import sys

    from resilient_dsc.sweeps.api import resolve_backend

    plan = make_plan(load_spec(write_spec(tmp_path)))
    assert resolve_backend("reference", plan) == ("reference", "asked for in the spec")
    monkeypatch.setitem(sys.modules, "resilient_dsc.sim.compiled", None)  # import fails
    backend, why = resolve_backend("auto", plan)
    assert backend == "reference" and "compiled backend unavailable" in why
    with pytest.raises(InputError, match=r"tiny\.toml: backend: 'compiled' is not usable"):
        resolve_backend("compiled", plan)
