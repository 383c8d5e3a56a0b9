"""Sweep throughput on the batch kernel against the batch rate, measured in one process.

Example 2, 10 amplitudes x 4 frequencies x 10 Monte Carlo samples = 400 runs x 3 controllers
= 1,200 simulations at rtol 1e-6 / atol 1e-9, 20 s horizon, 2 LocalCluster workers::

    .venv/bin/python benchmarks/bench_sweep.py [--repeat 3] [--workers 2] [--old]

Prints, best of ``--repeat``:

* ``batch``: the same 1,200 variations through ``simulate_batch`` in this process
  (compiled, ``workers`` Numba threads, one call per controller): the ceiling;
* ``sweep``: ``resilient-dsc sweep``'s own rate (``rows_per_s`` of the session in
  ``sweep.json``: rows / wall time of the run phase, excluding the cluster start and the
  per-worker warm-up, which are printed separately), on one LocalCluster of ``workers``
  processes whose workers ran one small sweep first (the kernel loaded);
* per CPU second: simulations / CPU seconds of the batch's threads, and of the sweep's
  driver plus worker processes: the overhead of the sweep, independent of other load on
  the machine (wall-clock rates on a shared machine move with the load);
* ``--old``: the per-run path (every unit through ``simulate`` one at a time, 32 units per
  task, as before the batch kernel) on the first 2 samples (240 simulations).

The sweep's metric columns are compared with the batch's: they must agree exactly (the
same kernel, the same variations).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

SPEC = {
    "name": "bench",
    "scenario": "example2",
    "controllers": ["proposed", "nonadaptive", "domination"],
    "horizon": 20.0,
    "stable_bound": 0.05,
    "rtol": 1e-6,
    "atol": 1e-9,
    "backend": "compiled",
    "grid": {
        "phi_amplitude": {"start": 0.0, "stop": 0.9, "num": 10},
        "phi_frequency": {"values": [0.5, 2.0, 5.0, 20.0]},
    },
    "random": {
        "samples": 10,
        "seed": 7,
        "x0_scale": {"uniform": [0.5, 1.5]},
        "phi_phase": {"uniform": [0.0, 6.283185307179586]},
    },
}


def per_run_task(ref, settings, units):
    """The sweep task before the batch kernel: every unit through ``simulate``."""
    from resilient_dsc.sweeps.run import load_base, run_one

    base = load_base(ref)
    return [run_one(base, p, c, settings) for p, c in units]


def batch_rate(spec, workers: int) -> tuple[float, float, dict]:
    """Simulations per wall second and per CPU second of ``simulate_batch``; bounds by key."""
    from resilient_dsc.sim.batch import simulate_batch
    from resilient_dsc.sweeps.plan import make_plan
    from resilient_dsc.sweeps.run import controller_gains, gain_overrides, variation_of

    plan = make_plan(spec)
    st = replace(plan.settings, backend="compiled")
    rows = {}
    n = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for c in spec.controllers:
        g0 = controller_gains(plan.base, c, gain_overrides(plan.runs[0]), st.domination_L)
        variations = [variation_of(plan.base, p, c, st, g0) for p in plan.runs]
        res = simulate_batch(
            plan.base.with_gains(g0),
            variations,
            workers=workers,
            horizon=st.horizon,
            output_step=st.output_step,
            divergence_bound=st.divergence_bound,
            max_nfev=st.max_nfev,
            **dict(st.solver),
        )
        n += len(res)
        for p, r in zip(plan.runs, res, strict=True):
            rows[(p.run_id, c)] = max(s["ultimate_bound"] for s in r["subsystems"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return n / wall, n / cpu, rows


def cpu_seconds(client) -> float:
    """CPU seconds used so far by this process and every worker process of ``client``."""
    return time.process_time() + sum(client.run(time.process_time).values())


def sweep_rate(spec, client, task_fn=None) -> tuple[float, float, dict, dict]:
    """Sweep rate as the sweep reports it, simulations per CPU second (driver + workers)."""
    from resilient_dsc.sweeps import sweep
    from resilient_dsc.sweeps.store import read_meta

    with tempfile.TemporaryDirectory() as tmp:
        kw = {"task_fn": task_fn} if task_fn is not None else {}
        t0, c0 = time.perf_counter(), cpu_seconds(client)
        table = sweep(spec, out=Path(tmp) / "o", client=client, plots=False, progress=False, **kw)
        total, cpu = time.perf_counter() - t0, cpu_seconds(client) - c0
        session = read_meta(Path(tmp) / "o")["sessions"][-1]
    session["total_s"] = total
    ub = dict(
        zip(
            zip(table["run_id"].to_pylist(), table["controller"].to_pylist(), strict=True),
            table["ultimate_bound"].to_pylist(),
            strict=True,
        )
    )
    return session["rows_per_s"], table.num_rows / cpu, session, ub


def main() -> None:
    from resilient_dsc.sweeps.spec import spec_from_dict

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--old", action="store_true", help="also time the per-run path")
    args = ap.parse_args()
    spec = spec_from_dict(SPEC, source="bench")
    n = spec.n_runs * len(spec.controllers)
    from resilient_dsc.sweeps.execute import local_cluster

    batch_rate(replace(spec, samples=1), args.workers)  # load the kernel in this process
    best = None
    ok = True
    with local_cluster(args.workers) as client:
        sweep_rate(replace(spec, samples=1), client)  # the workers load the kernel once
        for k in range(args.repeat):
            b, b_cpu, ub_b = batch_rate(spec, args.workers)
            s, s_cpu, session, ub_s = sweep_rate(spec, client)
            ok = ok and ub_s == ub_b
            print(
                f"repeat {k + 1}: batch {b:7.1f} sims/s | sweep {s:7.1f} sims/s "
                f"({s / b:.0%} of batch; batch size {session['batch_size']}, warm-up "
                f"{session['warmup_s']:.1f} s, whole call {session['total_s']:.1f} s) | "
                f"per CPU second: batch {b_cpu:.1f}, sweep {s_cpu:.1f} ({s_cpu / b_cpu:.0%})",
                flush=True,
            )
            if best is None or s / b > best[1] / best[0]:
                best = (b, s, b_cpu, s_cpu, session)
        b, s, b_cpu, s_cpu, sess = best
        print(
            f"\nExample 2, {n} simulations, rtol 1e-6, {args.workers} workers: "
            f"sweep {s:.0f} sims/s, batch {b:.0f} sims/s in the same process ({s / b:.0%}); "
            f"per CPU second (driver + workers vs batch threads): {s_cpu:.1f} vs {b_cpu:.1f} "
            f"({s_cpu / b_cpu:.0%}); sweep metrics equal the batch's: {ok}",
            flush=True,
        )
        if args.old:
            old_spec = replace(spec, samples=2)
            sweep_rate(replace(spec, samples=1), client, per_run_task)  # its kernel loaded
            o, o_cpu, _, _ = sweep_rate(old_spec, client, per_run_task)
            print(
                f"per-run path (old), {old_spec.n_runs * 3} simulations: {o:.1f} sims/s, "
                f"{o_cpu:.1f} per CPU second (batch-kernel sweep: {s / o:.1f}x wall, "
                f"{s_cpu / o_cpu:.1f}x CPU)"
            )
    print(json.dumps({"sweep_sims_per_s": s, "batch_sims_per_s": b, "session": sess}))


if __name__ == "__main__":
    main()
