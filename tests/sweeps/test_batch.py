"""Sweep tasks on the compiled batch: the same rows as the per-run compiled path."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from resilient_dsc.sweeps.execute import default_batch_size
from resilient_dsc.sweeps.plan import make_plan
from resilient_dsc.sweeps.run import (
    METRICS,
    controller_gains,
    gain_overrides,
    run_one,
    run_scenario,
    run_task,
    variation_of,
)
from resilient_dsc.sweeps.spec import spec_from_dict

pytest.importorskip("numba")

SPEC = {
    "scenario": "example2",
    "controllers": ["proposed", "nonadaptive", "domination"],
    "stable_bound": 0.05,
    "horizon": 2.0,
    "output_step": 0.05,
    "backend": "compiled",
    "method": "RK45",
    "rtol": 1e-6,
    "atol": 1e-9,
    "grid": {
        "phi_amplitude": {"values": [0.3, 0.9]},
        "phi_frequency": {"values": [1.0, 8.0]},
        "gain.alpha[2]": {"values": [2.0, 3.0]},
        "gain.L": {"values": [2.5]},
    },
    "random": {
        "samples": 2,
        "seed": 3,
        "x0_scale": {"uniform": [0.5, 1.5]},
        "phi_phase": {"uniform": [0.0, 6.283185307179586]},
    },
}


def compiled_plan(data):
    plan = make_plan(spec_from_dict(data))
    return plan, replace(plan.settings, backend="compiled")


def test_batch_rows_equal_the_per_run_compiled_rows():
    plan, st = compiled_plan(SPEC)
    units = plan.units  # 16 runs x 3 controllers, interleaved
    rows = run_task(plan.ref, st, units)
    assert [(r["run_id"], r["controller"]) for r in rows] == [(p.run_id, c) for p, c in units]
    statuses = set()
    for (p, c), row in zip(units, rows, strict=True):
        one = run_one(plan.base, p, c, st)
        assert row["status"] == one["status"] and row["message"] == one["message"]
        statuses.add(row["status"])
        for m in METRICS:
            a, b = row[m], one[m]
            if a is None or b is None:
                assert a == b, m
            else:  # the same kernel and tableau: agreement far inside the test tolerances
                assert a == pytest.approx(b, rel=1e-9, abs=1e-12), (m, p.values, c)
        assert {k: row[k] for k in row if k not in METRICS and k != "wall_s"} == {
            k: one[k] for k in one if k not in METRICS and k != "wall_s"
        }
        assert row["wall_s"] > 0
    assert statuses <= {"stable", "unstable"}


def test_variation_is_the_scenario_of_the_run():
    plan, st = compiled_plan(SPEC)
    from resilient_dsc.sim.batch import apply_variation

    for p in plan.runs[:5]:
        for c in SPEC["controllers"]:
            g0 = controller_gains(plan.base, c, gain_overrides(plan.runs[0]), st.domination_L)
            var = variation_of(plan.base, p, c, st, g0)
            built = apply_variation(plan.base.with_gains(g0), var)
            want = run_scenario(plan.base, p, c, st)
            assert [s.controller for s in built.subsystems] == [
                s.controller for s in want.subsystems
            ]
            assert [s.model.x0 for s in built.subsystems] == [s.model.x0 for s in want.subsystems]
            for t in (0.0, 0.7, 1.9):
                a, b = built.plant.phi(t), want.plant.phi(t)
                assert list(map(list, a)) == list(map(list, b))


def test_failures_and_divergence_in_a_batch_are_rows():
    data = {**SPEC, "max_nfev": 50, "controllers": ["proposed", "domination"]}
    plan, st = compiled_plan(data)
    rows = run_task(plan.ref, st, plan.units[:4])
    assert {r["status"] for r in rows} == {"failed"}
    one = run_one(plan.base, plan.units[0][0], plan.units[0][1], st)
    assert rows[0]["message"] == one["message"] and "max_nfev = 50" in rows[0]["message"]
    assert all(rows[0][m] is None or math.isfinite(rows[0][m]) for m in METRICS)
    plan, st = compiled_plan({**SPEC, "divergence_bound": 0.5})
    rows = run_task(plan.ref, st, plan.units[:3])
    assert {r["status"] for r in rows} == {"diverged"}
    assert rows[0]["message"] == run_one(plan.base, *plan.units[0], st)["message"]


def test_a_batch_call_that_raises_falls_back_to_per_run_rows(monkeypatch):
    import resilient_dsc.sim.batch as batch

    plan, st = compiled_plan(SPEC)

    def broken(*args, **kwargs):
        raise RuntimeError("no batch today")

    monkeypatch.setattr(batch, "simulate_batch", broken)
    rows = run_task(plan.ref, st, plan.units[:3])
    for (p, c), row in zip(plan.units[:3], rows, strict=True):
        one = run_one(plan.base, p, c, st)
        assert row["status"] == one["status"] and row["ultimate_bound"] == one["ultimate_bound"]


def test_batch_sizes_keep_two_workers_busy():
    assert default_batch_size(1200, 2, "compiled") == 75  # 16 tasks
    assert default_batch_size(3600, 2, "compiled") == 225
    assert default_batch_size(10, 2, "compiled") == 10  # one task: nothing to share
    assert default_batch_size(10**6, 2, "compiled") == 600
    assert default_batch_size(3600, 2) == 32  # reference backend: as before


def test_in_process_sweep_equals_the_worker_tasks_and_resumes(tmp_path, capsys):
    """``workers=None`` (``--in-process``): the tasks Dask workers would run (same batches,
    same rows), here on every core; a rerun finds everything done."""
    import pyarrow.parquet as pq

    from resilient_dsc.cli import main
    from resilient_dsc.sweeps import sweep
    from resilient_dsc.sweeps.api import spread
    from resilient_dsc.sweeps.execute import batches
    from resilient_dsc.sweeps.store import read_meta

    data = {**SPEC, "controllers": ["proposed", "domination"]}
    table = sweep(data, out=tmp_path / "o", workers=None, progress=False, plots=False)
    plan, st = compiled_plan(data)
    size = default_batch_size(plan.n_units, 2, "compiled")
    on_workers = [r for b in batches(spread(plan.units), size) for r in run_task(plan.ref, st, b)]
    key = {(r["run_id"], r["controller"]): r for r in on_workers}
    got = table.to_pylist()
    assert len(got) == plan.n_units == len(key)
    for row in got:
        want = key[(row["run_id"], row["controller"])]
        assert {k: v for k, v in row.items() if k != "wall_s"} == {
            k: want[k] for k in row if k != "wall_s"
        }
    session = read_meta(tmp_path / "o")["sessions"][-1]
    assert session["in_process"] is True and session["batch_size"] == size
    # the command line: --in-process, and a rerun that finds every row done
    spec = tmp_path / "s.toml"
    import tomlkit

    spec.write_text(tomlkit.dumps(data))
    argv = ["sweep", str(spec), "--out", str(tmp_path / "c"), "--in-process", "--quiet"]
    assert main([*argv, "--no-plots"]) == 0
    assert "thread(s) in process" in capsys.readouterr().out
    assert pq.read_table(tmp_path / "c" / "results.parquet").num_rows == plan.n_units
    assert main([*argv, "--no-plots"]) == 0  # nothing left to run
    assert read_meta(tmp_path / "c")["sessions"][-1]["in_process"] is True


def test_a_sweep_without_a_method_chooses_one_per_controller_once(tmp_path, monkeypatch):
    """No method named: the driver makes the batch's choice once per controller over all the
    sweep's points (LSODA's probe at most once each), records it in sweep.json, and every
    task runs it: the rows equal those of the same sweep with that method named."""
    import resilient_dsc.sim.batch as batch
    from resilient_dsc.sweeps import sweep
    from resilient_dsc.sweeps.store import read_meta

    probes = []
    real = batch._probe_multistep
    monkeypatch.setattr(
        batch, "_probe_multistep", lambda *a: probes.append(1) or real(*a), raising=True
    )
    grid = {"phi_amplitude": {"values": [0.2 + 0.1 * k for k in range(8)]}}
    grid["phi_frequency"] = {"values": [1.0 + k for k in range(8)]}
    data = {k: v for k, v in SPEC.items() if k not in ("method", "random", "grid")}
    data.update(controllers=["proposed", "domination"], grid=grid, batch_size=16)
    auto = sweep(data, out=tmp_path / "auto", workers=None, progress=False, plots=False)
    chosen = read_meta(tmp_path / "auto")["methods"]
    assert set(chosen) == {"proposed", "domination"} and len(probes) == 2
    assert all(v["method"] in ("RK45", "LSODA") and v["choice"] for v in chosen.values())
    for controller, v in chosen.items():
        named = sweep(
            {**data, "controllers": [controller], "method": v["method"]},
            out=tmp_path / controller,
            workers=None,
            progress=False,
            plots=False,
        )
        want = {r["run_id"]: r for r in named.to_pylist()}
        for row in auto.to_pylist():
            if row["controller"] == controller:
                other = want[row["run_id"]]
                assert {k: v for k, v in row.items() if k != "wall_s"} == {
                    k: other[k] for k in row if k != "wall_s"
                }
