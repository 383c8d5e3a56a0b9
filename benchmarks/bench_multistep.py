"""The compiled multistep integrator LSODA against compiled RK45 and SciPy's LSODA.

For Example 1 and Example 2 (proposed controller, horizon 8 s, rtol 1e-6, atol 1e-9):
right-hand-side calls (finite-difference Jacobian columns included) and the error against a
tight compiled DOP853 run (rtol 1e-11, atol 1e-13): the largest |x_{i,j}| deviation on the
output grid at t = 0.5..8 s, and at t = 5, 8 s only (Example 1's early transient sets the
first), for

* ``simulate(backend="compiled", method="LSODA")`` (this project's port, ``multistep_src``),
* ``simulate(backend="compiled", method="RK45")``,
* ``simulate(backend="reference", method="LSODA")`` (SciPy's LSODA on the Python RHS),

then the wall time of whole ``simulate`` calls, compiled LSODA against compiled RK45 (warm
cache, min / median / max of ``--repeats`` calls) and the ratios. The first run of each
plant and method compiles (about a minute per pair on a 2-core machine).

    python benchmarks/bench_multistep.py [--repeats 7] [--examples example2,example1] [--horizon 8]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from resilient_dsc import simulate

HORIZON = 8.0
TOL = {"rtol": 1e-6, "atol": 1e-9}
TIGHT = {"rtol": 1e-11, "atol": 1e-13}
T_FROM = 0.5


def plant_error(result, reference, at=None) -> float:
    """Largest |x_{i,j}| deviation from ``reference`` on the grid points with t >= 0.5 s
    (``at``: only at these times)."""
    keep = result.t >= T_FROM if at is None else np.isin(np.round(result.t, 9), at)
    names = [k for k in result.signals if k.startswith("x") and "_" in k]
    return max(float(np.max(np.abs(result[k][keep] - reference[k][keep]))) for k in names)


def wall(name: str, method: str, repeats: int, horizon: float) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(name, backend="compiled", method=method, horizon=horizon, **TOL)
        times.append(time.perf_counter() - start)
    return times


def bench(name: str, repeats: int, horizon: float) -> None:
    ref = simulate(name, backend="compiled", method="DOP853", horizon=horizon, **TIGHT)
    rows = {
        "compiled LSODA": simulate(
            name, backend="compiled", method="LSODA", horizon=horizon, **TOL
        ),
        "compiled RK45": simulate(name, backend="compiled", method="RK45", horizon=horizon, **TOL),
        "SciPy LSODA": simulate(name, backend="reference", method="LSODA", horizon=horizon, **TOL),
    }
    print(f"\n{name}, T = {horizon:g} s, rtol 1e-6 atol 1e-9 (reference DOP853 rtol 1e-11)")
    print(f"  {'method':<16} {'RHS calls':>10} {'steps':>7} {'error':>9} {'at 5, 8 s':>9}")
    for label, res in rows.items():
        s = res.stats
        err = plant_error(res, ref)
        late = plant_error(res, ref, at=[5.0, 8.0])
        print(
            f"  {label:<16} {s['nfev']:>10,} {s['steps']:>7,} {err:>9.2e} {late:>9.2e}  "
            f"{res.status}"
        )
    calls = {k: v.stats["nfev"] for k, v in rows.items()}
    print(
        f"  RHS calls: compiled LSODA / compiled RK45 = "
        f"{calls['compiled LSODA'] / calls['compiled RK45']:.3f}, "
        f"compiled LSODA / SciPy LSODA = {calls['compiled LSODA'] / calls['SciPy LSODA']:.3f}"
    )
    t_ms = wall(name, "LSODA", repeats, horizon)
    t_rk = wall(name, "RK45", repeats, horizon)
    for label, ts in (("LSODA", t_ms), ("RK45", t_rk)):
        print(
            f"  simulate compiled {label:<6} wall min {min(ts) * 1e3:7.1f} ms, "
            f"median {statistics.median(ts) * 1e3:7.1f} ms, max {max(ts) * 1e3:7.1f} ms"
        )
    print(
        f"  wall ratio LSODA / RK45 (min): {min(t_ms) / min(t_rk):.2f}, "
        f"(median): {statistics.median(t_ms) / statistics.median(t_rk):.2f}"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--examples", default="example2,example1")
    p.add_argument("--horizon", type=float, default=HORIZON, help="simulated time (s)")
    args = p.parse_args()
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for name in args.examples.split(","):
        bench(name.strip(), args.repeats, args.horizon)
    print(f"\nload average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
