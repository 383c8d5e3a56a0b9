"""Tsit5 against RK45 at equal accuracy, compiled, on Example 1 and Example 2.

For each example (proposed controller, ``--horizon``, default 20 s) and each method, a ladder
of tolerances (rtol = 1e-4 .. 1e-9, atol = rtol / 1000): the error against a tight compiled
DOP853 run (rtol 1e-12, atol 1e-14), the largest |x_{i,j}| deviation on the output grid at
t >= 0.5 s; the right-hand-side calls; and the wall time of the whole ``simulate`` call
(warm cache, the minimum of ``--repeats`` calls). Both methods' (error, calls) and (error,
time) curves are interpolated in log-log at common errors, and the ratios Tsit5 / RK45 are
printed there (below 1: Tsit5 needs less). Same process, same machine state.

    python benchmarks/bench_tsit5.py [--repeats 5] [--examples example2,example1] [--horizon 20]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from resilient_dsc import simulate

RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
TIGHT = {"rtol": 1e-12, "atol": 1e-14}
T_FROM = 0.5
METHODS = ("RK45", "Tsit5")


def plant_error(result, reference) -> float:
    """Largest |x_{i,j}| deviation from ``reference`` on the grid points with t >= 0.5 s."""
    keep = result.t >= T_FROM
    names = [k for k in result.signals if k.startswith("x") and "_" in k]
    return max(float(np.max(np.abs(result[k][keep] - reference[k][keep]))) for k in names)


def ladder(name: str, method: str, ref, repeats: int, horizon: float) -> np.ndarray:
    """Rows ``(rtol, error, nfev, best wall s)`` of ``method`` over :data:`RTOLS`."""
    rows = []
    for rtol in RTOLS:
        kw = dict(backend="compiled", method=method, horizon=horizon, rtol=rtol, atol=rtol / 1e3)
        r = simulate(name, **kw)
        best = np.inf
        for _ in range(repeats):
            start = time.perf_counter()
            simulate(name, **kw)
            best = min(best, time.perf_counter() - start)
        rows.append((rtol, plant_error(r, ref), r.stats["nfev"], best))
    return np.array(rows)


def at_error(rows: np.ndarray, column: int, errors: np.ndarray) -> np.ndarray:
    """log-log interpolation of ``rows[:, column]`` at ``errors`` (NaN outside the ladder)."""
    order = np.argsort(rows[:, 1])
    le, lv = np.log(rows[order, 1]), np.log(rows[order, column])
    out = np.exp(np.interp(np.log(errors), le, lv, left=np.nan, right=np.nan))
    return out


def bench(name: str, repeats: int, horizon: float) -> None:
    ref = simulate(name, backend="compiled", method="DOP853", horizon=horizon, **TIGHT)
    data = {m: ladder(name, m, ref, repeats, horizon) for m in METHODS}
    print(f"\n{name}, horizon {horizon:g} s, atol = rtol / 1000")
    print(f"{'method':<7} {'rtol':>7} {'error':>9} {'RHS calls':>10} {'wall ms':>9}")
    for m, rows in data.items():
        for rtol, err, nfev, wall in rows:
            print(f"{m:<7} {rtol:7.0e} {err:9.2e} {int(nfev):>10,} {1e3 * wall:9.2f}")
    lo = max(rows[:, 1].min() for rows in data.values())
    hi = min(rows[:, 1].max() for rows in data.values())
    if not lo < hi:
        print("no common error range")
        return
    errors = np.geomspace(lo, hi, 5)
    print(f"{'error':>9} {'calls Tsit5/RK45':>17} {'time Tsit5/RK45':>16}")
    for e in errors:
        calls = at_error(data["Tsit5"], 2, [e])[0] / at_error(data["RK45"], 2, [e])[0]
        wall = at_error(data["Tsit5"], 3, [e])[0] / at_error(data["RK45"], 3, [e])[0]
        print(f"{e:9.2e} {calls:17.3f} {wall:16.3f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--examples", default="example2,example1")
    p.add_argument("--horizon", type=float, default=20.0)
    a = p.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    for name in a.examples.split(","):
        bench(name, a.repeats, a.horizon)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")


if __name__ == "__main__":
    main()
