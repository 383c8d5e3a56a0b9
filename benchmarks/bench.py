"""The issue-4 benchmark table: every figure measured in this process against its baseline.

Run ``resilient-dsc bench [--quick] [--json]`` (which loads this file) or
``python benchmarks/bench.py [--quick] [--json]``. Rows:

* Example 1 / Example 2, 20 s: the plain SciPy script of ``baseline_scipy.py`` (RK45,
  rtol 1e-6, atol 1e-9, Python RHS written from SPEC) against ``simulate(...,
  backend="compiled")`` at the *same* method and tolerances, after one warm-up run; the
  ratio is median(baseline) / median(compiled); min/median/max of the repeats are printed.
  The compiled run at the scenario's own (tight) tolerances is reported as well.
* batch: ``simulate_batch`` of Example 2 ``x0_scale`` variations, runs per second.
* ring: ``pendulum_ring(N)`` for 20 s, metrics only, N = 100, 1000, 10000, the fitted exponent
  of wall time in N, and the peak RSS of a separate process running N = 10^4.
* cold ``resilient-dsc run example1 --backend compiled --no-plots`` with a warm cache, and the
  compile time of a new expression shape cold vs cached (separate processes).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BASE_METHOD = {"method": "RK45", "rtol": 1e-6, "atol": 1e-9}
LOOSE = {"method": "RK45", "rtol": 1e-3, "atol": 1e-6}  # solve_ivp's defaults


def _baseline():
    spec = importlib.util.spec_from_file_location("baseline_scipy", HERE / "baseline_scipy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _spread(values: list[float]) -> dict:
    return {
        "min": min(values),
        "median": statistics.median(values),
        "max": max(values),
        "n": len(values),
    }


def example_row(name: str, repeats: int) -> dict:
    """Baseline script vs compiled path on one paper example (same method, tolerances)."""
    from resilient_dsc import simulate

    base = _baseline()
    base.RTOL, base.ATOL = BASE_METHOD["rtol"], BASE_METHOD["atol"]
    simulate(name, backend="compiled", **BASE_METHOD)  # warm-up (compile or load the cache)
    b_times, b_nfev = [], 0
    c_times, c_nfev = [], 0
    for _ in range(repeats):
        wall, b_nfev, _ = base.run(name)
        b_times.append(wall)
        res = simulate(name, backend="compiled", **BASE_METHOD)
        c_times.append(res.stats["wall_s"])
        c_nfev = res.stats["nfev"]
    tight = [simulate(name, backend="compiled").stats for _ in range(max(1, repeats // 2))]
    b, c = _spread(b_times), _spread(c_times)
    return {
        "what": f"{name}, 20 s, compiled vs SciPy RK45 script (rtol 1e-6, atol 1e-9)",
        "baseline_s": b,
        "baseline_nfev": b_nfev,
        "compiled_s": c,
        "compiled_nfev": c_nfev,
        "ratio": b["median"] / c["median"],
        "ratio_range": [b["min"] / c["max"], b["max"] / c["min"]],
        "default_tolerances": {
            "method": tight[0]["method"],
            "rtol": tight[0]["rtol"],
            "atol": tight[0]["atol"],
            "nfev": tight[0]["nfev"],
            "wall_s": _spread([s["wall_s"] for s in tight]),
        },
    }


def batch_row(runs: int, repeats: int, settings: dict | None = None) -> dict:
    from resilient_dsc.sim.batch import simulate_batch

    settings = settings or BASE_METHOD
    variations = [{"x0_scale": float(s)} for s in np.linspace(0.5, 1.5, runs)]
    simulate_batch("example2", variations[:4], **settings)  # warm-up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = simulate_batch("example2", variations, **settings)
        rates.append(runs / (time.perf_counter() - start))
    ok = sum(r["status"] == "ok" for r in out)
    import numba

    tol = f"{settings['method']} rtol {settings['rtol']:g}, atol {settings['atol']:g}"
    return {
        "what": f"batch of {runs} Example 2 variations (x0_scale), {tol}",
        "runs_per_s": _spread(rates),
        "ok_runs": ok,
        "threads": numba.get_num_threads(),
    }


def ring_row(sizes: list[int]) -> dict:
    from resilient_dsc.scenarios.ring import pendulum_ring
    from resilient_dsc.sim.batch import simulate_batch

    simulate_batch(pendulum_ring(4), [{}], horizon=0.1, **BASE_METHOD)  # warm-up
    rows = []
    for N in sizes:
        t0 = time.perf_counter()
        sc = pendulum_ring(N)
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = simulate_batch(sc, [{}], **BASE_METHOD)[0]
        wall = time.perf_counter() - t0
        worst = max(s["ultimate_bound"] for s in out["subsystems"])
        rows.append(
            {
                "N": N,
                "build_s": build,
                "simulate_s": wall,
                "status": out["status"],
                "nfev": out["stats"]["nfev"],
                "max_ultimate_bound": worst,
            }
        )
    exponent = None
    if len(rows) >= 2:
        x = np.log([r["N"] for r in rows])
        y = np.log([r["simulate_s"] for r in rows])
        exponent = float(np.polyfit(x, y, 1)[0])
    return {
        "what": "pendulum_ring(N), 20 s, metrics only, RK45 rtol 1e-6",
        "sizes": rows,
        "fitted_exponent": exponent,
    }


_RING_MEMORY = """
import resource, time, json
from resilient_dsc.scenarios.ring import pendulum_ring
from resilient_dsc.sim.batch import simulate_batch
t0 = time.perf_counter()
out = simulate_batch(pendulum_ring({N}), [{{}}], method="RK45", rtol=1e-6, atol=1e-9)[0]
print(json.dumps({{"status": out["status"], "wall_s": time.perf_counter() - t0,
                  "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def ring_memory_row(N: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _RING_MEMORY.format(N=N)], capture_output=True, text=True, check=True
    )
    data = json.loads(out.stdout.strip().splitlines()[-1])
    return {"what": f"peak memory, ring N = {N}, metrics only (separate process)", **data}


def cli_row(repeats: int) -> dict:
    """Cold process ``resilient-dsc run example1 --backend compiled --no-plots`` (warm cache)."""
    exe = Path(sys.executable).with_name("resilient-dsc")
    cmd = [str(exe), "run", "example1", "--backend", "compiled", "--no-plots"]
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        cmd += ["--out", tmp]
        subprocess.run(cmd, capture_output=True, check=True)  # make sure the cache is warm
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            times.append(time.perf_counter() - t0)
    return {
        "what": "cold `resilient-dsc run example1 --backend compiled --no-plots`, cache warm",
        "wall_s": _spread(times),
    }


_COMPILE = """
import time
t0 = time.perf_counter()
from resilient_dsc import simulate
r = simulate("example2", backend="compiled", horizon=0.5)
print(time.perf_counter() - t0)
"""


def compile_row() -> dict:
    """First run of a scenario in a fresh cache (compile) vs a second process (cached)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, RESILIENT_DSC_CACHE=tmp)
        walls = []
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", _COMPILE],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            walls.append(float(out.stdout.strip().splitlines()[-1]))
    return {
        "what": "import + first simulate of Example 2 in a new process",
        "cold_cache_s": walls[0],
        "warm_cache_s": walls[1],
    }


def measure(quick: bool = False, progress=print) -> list[dict]:
    repeats = 3 if quick else 7
    rows = []
    for name in ("example1", "example2"):
        progress(f"bench: {name} ...")
        rows.append(example_row(name, repeats))
    progress("bench: batch ...")
    rows.append(batch_row(200 if quick else 1000, 2 if quick else 3))
    # Monte Carlo metrics at solve_ivp's default tolerances
    rows.append(batch_row(200 if quick else 1000, 2 if quick else 3, LOOSE))
    progress("bench: ring ...")
    rows.append(ring_row([100, 1000] if quick else [100, 1000, 10000]))
    if not quick:
        progress("bench: ring memory (N = 10^4, separate process) ...")
        rows.append(ring_memory_row(10000))
        progress("bench: compile cold vs cached (separate processes) ...")
        rows.append(compile_row())
    progress("bench: cold CLI run ...")
    rows.append(cli_row(2 if quick else 3))
    return rows


def _fmt(s: dict, unit: float = 1e3, suffix: str = "ms") -> str:
    return (
        f"{s['median'] * unit:.4g} {suffix} (min {s['min'] * unit:.4g}, max {s['max'] * unit:.4g})"
    )


def table(rows: list[dict]) -> str:
    """Markdown table of the measured rows (target column from the issue)."""
    lines = ["| what | baseline | measured | target |", "|---|---|---|---|"]
    for r in rows:
        w = r["what"]
        if "ratio" in r:
            lo, hi = r["ratio_range"]
            d = r["default_tolerances"]
            lines.append(
                f"| {w} | SciPy script {_fmt(r['baseline_s'])}, {r['baseline_nfev']} "
                f"RHS calls | compiled {_fmt(r['compiled_s'])}: **{r['ratio']:.0f}x** "
                f"({lo:.0f}x..{hi:.0f}x) | >= 200x |"
            )
            lines.append(
                f"| {w.split(',')[0]} at default tolerances ({d['method']} rtol "
                f"{d['rtol']:g}) | - | {_fmt(d['wall_s'])}, {d['nfev']} RHS calls | - |"
            )
        elif "runs_per_s" in r:
            s = r["runs_per_s"]
            lines.append(
                f"| {w} | - | **{s['median']:.0f} runs/s** (min {s['min']:.0f}, max "
                f"{s['max']:.0f}), {r['threads']} threads | >= 1000 runs/s |"
            )
        elif "sizes" in r:
            parts = ", ".join(
                f"N = {x['N']}: {x['simulate_s']:.3g} s ({x['status']})" for x in r["sizes"]
            )
            e = r["fitted_exponent"]
            lines.append(
                f"| {w} | - | {parts}; exponent **{e:.2f}** | N = 10^4 < 60 s, exponent <= 1.1 |"
            )
        elif "peak_rss_mib" in r:
            lines.append(
                f"| {w} | - | **{r['peak_rss_mib']:.0f} MiB** ({r['wall_s']:.3g} s) | < 2 GiB |"
            )
        elif "cold_cache_s" in r:
            lines.append(
                f"| {w} | - | cold cache {r['cold_cache_s']:.3g} s, cached "
                f"{r['warm_cache_s']:.3g} s | - |"
            )
        elif "wall_s" in r:
            lines.append(f"| {w} | - | **{_fmt(r['wall_s'], 1, 's')}** | < 5 s |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats, no N = 10^4")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    a = p.parse_args(argv)
    rows = measure(a.quick, progress=lambda m: print(m, file=sys.stderr))
    print(json.dumps(rows, indent=2) if a.json else table(rows))
    return 0


__all__ = ["measure", "table"]

if __name__ == "__main__":
    raise SystemExit(main())
