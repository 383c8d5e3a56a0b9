"""The performance table: what users call, timed as a whole, at equal or better accuracy.

Run ``resilient-dsc bench [--quick] [--json]`` (which loads this file) or
``python benchmarks/bench.py [--quick] [--json]``. Every figure is measured in this one process
against its baseline, interleaved, after a warm-up; min/median/max over the repeats.

Rows:

* **Example 2 / Example 1, 20 s**: the plain SciPy script of ``baseline_scipy.py`` (RK45,
  rtol 1e-6, atol 1e-9, Python RHS written from the paper) against the *whole public call*
  ``simulate(name, rtol=1e-6, atol=1e-9)`` with defaults otherwise (the row says which backend
  and method that picked), and against the explicit ``simulate(name, backend="compiled",
  method="RK45", rtol=1e-6, atol=1e-9)``. The kernel time (``result.stats["wall_s"]``) is
  printed beside the whole call as a breakdown only. Both sides are compared with a tight
  reference (the compiled DOP853 at rtol 1e-12, atol 1e-14, which agrees with the SciPy
  reference path): the largest error over the plant states x_{i,j} on the output grid (every
  closed-loop state in the JSON; Example 1 from t = 5 s: its chaotic first seconds set the
  error, not the tolerance). A ratio is marked "equal or better accuracy" only when our error
  is not larger (to 6 significant digits).
* **batch**: ``simulate_batch`` of 1,000 Example 2 ``x0_scale`` variations, runs per second.
* **sweep**: ``resilient_dsc.sweeps.sweep`` of the grid and draws of
  ``sweeps/example2_phi.toml`` at the batch row's settings (proposed controller, RK45 rtol
  1e-6: 1,200 simulations) on 2 workers, the rate the sweep itself reports (``sweep.json``),
  and its share of the batch rate.
* **processes**: ``resilient-dsc run ring:10000 --no-plots --rtol 1e-6 --atol 1e-9`` (the
  batch row's accuracy; wall, peak RSS
  via ``/usr/bin/time -v`` when present), ``resilient-dsc run example1 --u-max 50 --no-plots``
  (wall, exit code, outcome; with a time limit), a cold ``run example1 --backend compiled``,
  and the compile time of a new expression shape (cold vs cached).

A row whose feature is missing or that did not finish says so instead of a number.
``--quick``: fewer repeats, a 200-run batch, ``ring:1000``, no sweep, no compile row.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
USER = {"rtol": 1e-6, "atol": 1e-9}  #: what the user asks for (defaults otherwise)
EXPLICIT = {"backend": "compiled", "method": "RK45", **USER}
TIGHT = {"backend": "compiled", "method": "DOP853", "rtol": 1e-12, "atol": 1e-14}
ERROR_FROM = {"example1": 5.0, "example2": 0.0}  #: error measured on t >= this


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


@lru_cache(maxsize=4)
def state_names(name: str) -> tuple[str, ...]:
    """Closed-loop state names in the layout of ClosedLoop (= the baseline script's)."""
    from resilient_dsc.control import make_controller
    from resilient_dsc.scenarios import load_scenario
    from resilient_dsc.sim.closed_loop import ClosedLoop
    from resilient_dsc.sim.simulate import resolve_gains

    sc = load_scenario(name)
    loop = ClosedLoop(sc.plant, [make_controller(g) for g in resolve_gains(sc, None)])
    return tuple(loop.state_names())


@lru_cache(maxsize=4)
def tight_reference(name: str):
    """``(t, X (K, n_states))`` of the tight run."""
    from resilient_dsc import simulate

    r = simulate(name, **TIGHT).raise_for_status()
    return r.t, np.column_stack([r[n] for n in state_names(name)])


def error_of(name: str, t: np.ndarray, X: np.ndarray, plant_only: bool = True) -> float:
    """Largest |state - tight reference| on the output grid (from ERROR_FROM[name]) over the
    plant states x_{i,j} (``plant_only``) or every closed-loop state."""
    t_ref, X_ref = tight_reference(name)
    if t.shape != t_ref.shape or not np.allclose(t, t_ref, rtol=0, atol=1e-9):
        return float("nan")
    late = t_ref >= ERROR_FROM[name]
    cols = [k for k, n in enumerate(state_names(name)) if re.match(r"x\d+_\d+$", n)]
    cols = cols if plant_only else list(range(X.shape[1]))
    return float(np.max(np.abs(X[late][:, cols] - X_ref[late][:, cols])))


def equal_or_better(ours: float, theirs: float) -> bool:
    """Our error is not larger (equal to 6 significant digits counts as equal: the same
    steps give the same error up to rounding)."""
    return bool(ours <= theirs * (1.0 + 1e-6))


def result_error(name: str, result, plant_only: bool = True) -> float:
    X = np.column_stack([result[n] for n in state_names(name)])
    return error_of(name, result.t, X, plant_only)


def _whole_call(name: str, kw: dict):
    from resilient_dsc import simulate

    start = time.perf_counter()
    r = simulate(name, **kw)
    return time.perf_counter() - start, r


def example_row(name: str, repeats: int) -> dict:
    """Baseline script vs the whole ``simulate`` call (defaults, and explicit compiled RK45)."""
    base = _baseline()
    base.RTOL, base.ATOL = USER["rtol"], USER["atol"]
    variants = {
        "defaults": dict(USER),
        "compiled RK45": dict(EXPLICIT),
        "compiled LSODA": {**EXPLICIT, "method": "LSODA"},
    }
    for kw in variants.values():  # warm-up: compile or load the cache, fill the caches
        _whole_call(name, kw)
    _, b_nfev, Yb = base.run(name, full=True)
    b_err = error_of(name, tight_reference(name)[0], Yb.T)
    b_err_all = error_of(name, tight_reference(name)[0], Yb.T, plant_only=False)
    b_times: list[float] = []
    sides: dict[str, dict] = {k: {"whole": [], "kernel": [], "result": None} for k in variants}
    slow = set()
    for _ in range(repeats):
        b_times.append(base.run(name)[0])
        for key, kw in variants.items():
            if key in slow:
                continue
            wall, r = _whole_call(name, kw)
            side = sides[key]
            side["whole"].append(wall)
            side["kernel"].append(r.stats["wall_s"])
            side["result"] = r
            if wall > 5.0:  # e.g. defaults still on the reference path: one repeat is enough
                slow.add(key)
    b = _spread(b_times)
    out = {
        "what": f"{name}, 20 s, simulate(..., rtol=1e-6, atol=1e-9)",
        "kind": "example",
        "baseline_s": b,
        "baseline_nfev": b_nfev,
        "baseline_error": b_err,
        "baseline_error_all_states": b_err_all,
        "sides": {},
    }
    for key, side in sides.items():
        r = side["result"]
        w, k = _spread(side["whole"]), _spread(side["kernel"])
        err = result_error(name, r)
        args = ", ".join(f"{a}={v!r}" for a, v in variants[key].items())
        out["sides"][key] = {
            "call": f"simulate({name!r}, {args})",
            "backend": r.stats.get("backend"),
            "method": r.stats.get("method"),
            "nfev": r.stats.get("nfev"),
            "whole_s": w,
            "kernel_s": k,
            "overhead_ratio": w["median"] / k["median"] if k["median"] > 0 else None,
            "error": err,
            "error_all_states": result_error(name, r, plant_only=False),
            "equal_or_better_accuracy": equal_or_better(err, b_err),
            "ratio": b["median"] / w["median"],
            "ratio_range": [b["min"] / w["max"], b["max"] / w["min"]],
        }
    return out


def batch_row(runs: int, repeats: int, method: str | None = "RK45") -> dict:
    """``simulate_batch`` of ``runs`` Example 2 variations; ``method=None``: the automatic
    choice (a batch this large measures LSODA against RK45 on the nominal run)."""
    from resilient_dsc.sim.batch import simulate_batch

    settings = {**USER} if method is None else {"method": method, **USER}
    variations = [{"x0_scale": float(s)} for s in np.linspace(0.5, 1.5, runs)]
    simulate_batch("example2", variations[:4], **settings)  # warm-up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = simulate_batch("example2", variations, **settings)
        rates.append(runs / (time.perf_counter() - start))
    import numba

    used = out[0]["stats"]["method"]
    label = f"automatic ({used})" if method is None else method
    return {
        "what": f"batch of {runs} Example 2 variations (x0_scale), {label}, rtol 1e-6, atol 1e-9",
        "kind": "batch",
        "runs_per_s": _spread(rates),
        "ok_runs": sum(r["status"] == "ok" for r in out),
        "threads": numba.get_num_threads(),
    }


#: the sweep row's settings: the batch row's (proposed controller, RK45 rtol 1e-6), on the
#: grid and draws of sweeps/example2_phi.toml (1,200 simulations)
SWEEP_OVERRIDES = {"controllers": ["proposed"], "method": "RK45", "rtol": 1e-6, "atol": 1e-9}


def sweep_row(batch_rate: float | None, method: str = "RK45") -> dict:
    """The grid of ``sweeps/example2_phi.toml`` at the batch row's settings on 2 workers; the
    rate the sweep writes to sweep.json."""
    what = (
        f"sweep: sweeps/example2_phi.toml's grid, proposed controller, {method} rtol 1e-6 (the "
        "batch row's settings), 2 workers, rate as the sweep reports it"
    )
    try:
        import tomllib

        import tomlkit

        from resilient_dsc.sweeps import sweep
    except ImportError as exc:  # pragma: no cover - the sweep extra
        return {"what": what, "kind": "note", "note": f"not available: {exc}"}
    spec = tomllib.loads((ROOT / "sweeps" / "example2_phi.toml").read_text())
    spec.update(SWEEP_OVERRIDES, method=method)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "example2_phi_rk45.toml"
        path.write_text(tomlkit.dumps(spec))
        start = time.perf_counter()
        table = sweep(path, out=Path(tmp) / "out", workers=2, progress=False, plots=False)
        wall = time.perf_counter() - start
        meta = json.loads((Path(tmp) / "out" / "sweep.json").read_text())
    session = meta["sessions"][-1]
    rate = session.get("rows_per_s")
    return {
        "what": what,
        "kind": "sweep",
        "simulations": table.num_rows,
        "sims_per_s": rate,
        "wall_s": wall,
        "backend": meta.get("backend"),
        "share_of_batch": rate / batch_rate if rate and batch_rate else None,
    }


def _time_v() -> str | None:
    return "/usr/bin/time" if Path("/usr/bin/time").exists() else None


def process_row(args: list[str], what: str, limit: float) -> dict:
    """``resilient-dsc ARGS`` as a separate process: wall, exit code, peak RSS, last line."""
    exe = Path(sys.executable).with_name("resilient-dsc")
    tv = _time_v()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [str(exe), *args, "--out", tmp]
        if tv:
            cmd = [tv, "-v", *cmd]
        start = time.perf_counter()
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            return {
                "what": what,
                "kind": "process",
                "note": f"did not finish within {limit:.0f} s (stopped)",
            }
        wall = time.perf_counter() - start
    rss = None
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    if m:
        rss = int(m.group(1)) / 1024
    lines = [
        line
        for line in (p.stdout + "\n" + p.stderr).splitlines()
        if line.strip() and not line.startswith("\t") and "Command being timed" not in line
    ]
    return {
        "what": what,
        "kind": "process",
        "wall_s": wall,
        "exit_code": p.returncode,
        "peak_rss_mib": rss,
        "outcome": next(
            (x for x in reversed(lines) if "wrote" in x or "error" in x), lines[-1] if lines else ""
        ),
    }


def cli_row(repeats: int) -> dict:
    """Cold process ``resilient-dsc run example1 --backend compiled --no-plots`` (warm cache)."""
    exe = Path(sys.executable).with_name("resilient-dsc")
    cmd = [str(exe), "run", "example1", "--backend", "compiled", "--no-plots"]
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        cmd += ["--out", tmp, "--method", "RK45", "--rtol", "1e-6", "--atol", "1e-9"]
        subprocess.run(cmd, capture_output=True, check=True)  # make sure the cache is warm
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            times.append(time.perf_counter() - t0)
    return {
        "what": "cold process `resilient-dsc run example1 --backend compiled --no-plots` "
        "(RK45 rtol 1e-6), cache warm",
        "kind": "cold",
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
        "kind": "compile",
        "cold_cache_s": walls[0],
        "warm_cache_s": walls[1],
    }


_NEW_PLANT = """
import sys, time
from resilient_dsc import load_scenario, simulate, simulate_batch
sc = load_scenario(sys.argv[1])
t0 = time.perf_counter()
r = simulate(sc, backend="compiled", rtol=1e-6, atol=1e-9)
t1 = time.perf_counter()
b = simulate_batch(sc, [{"x0_scale": s} for s in (0.5, 1.0, 1.5)], rtol=1e-6, atol=1e-9)
t2 = time.perf_counter()
assert r.status == "ok" and all(x["status"] == "ok" for x in b), (r.message, b)
print(t1 - t0, t2 - t1)
"""


def new_plant_row() -> dict:
    """First compiled ``simulate`` and first ``simulate_batch`` of a plant the engine has not
    seen (``benchmarks/data/user3x3.toml``: three third-order subsystems), in a new process,
    engine cached (the rows before compiled it)."""
    path = Path(__file__).with_name("data") / "user3x3.toml"
    out = subprocess.run(
        [sys.executable, "-c", _NEW_PLANT, str(path)], capture_output=True, text=True, check=True
    )
    first, batch = (float(v) for v in out.stdout.split())
    return {
        "what": "first compiled `simulate` (+ first `simulate_batch`) of a new plant "
        "(benchmarks/data/user3x3.toml, 27 states), new process, engine cached",
        "kind": "new_plant",
        "simulate_s": first,
        "batch_s": batch,
    }


def measure(quick: bool = False, progress=print) -> list[dict]:
    repeats = 3 if quick else 7
    rows = []
    for name in ("example2", "example1"):
        progress(f"bench: {name} (baseline script, whole simulate calls, tight reference) ...")
        rows.append(example_row(name, repeats))
    progress("bench: batch ...")
    batch = batch_row(200 if quick else 1000, 2 if quick else 3)
    rows.append(batch)
    auto = batch_row(200 if quick else 1000, 2 if quick else 3, method=None)
    rows.append(auto)
    if quick:
        rows.append({"what": "sweep Example 2", "kind": "note", "note": "skipped in --quick"})
    else:
        progress("bench: sweep (2 workers) ...")
        rows.append(sweep_row(batch["runs_per_s"]["median"]))
        rows.append(sweep_row(auto["runs_per_s"]["median"], method="LSODA"))
    N = 1000 if quick else 10000
    progress(f"bench: run ring:{N} as a process ...")
    rows.append(
        process_row(
            ["run", f"ring:{N}", "--no-plots", "--rtol", "1e-6", "--atol", "1e-9"],
            f"`resilient-dsc run ring:{N} --no-plots --rtol 1e-6 --atol 1e-9` as a process",
            300.0,
        )
    )
    progress("bench: run example1 --u-max 50 as a process ...")
    rows.append(
        process_row(
            ["run", "example1", "--u-max", "50", "--no-plots"],
            "`resilient-dsc run example1 --u-max 50 --no-plots` as a process",
            60.0 if quick else 120.0,
        )
    )
    progress("bench: cold CLI run ...")
    rows.append(cli_row(2 if quick else 3))
    progress("bench: first run of a new plant (new process) ...")
    rows.append(new_plant_row())
    if not quick:
        progress("bench: compile cold vs cached (separate processes) ...")
        rows.append(compile_row())
    return rows


def _ms(s: dict) -> str:
    return f"{s['median'] * 1e3:.4g} ms (min {s['min'] * 1e3:.4g})"


def table(rows: list[dict]) -> str:
    """Markdown table of the measured rows (target column from the issue)."""
    lines = [
        "| what | baseline | measured (whole call) | kernel (breakdown) | error vs tight "
        "reference | ratio | target |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        w, kind = r["what"], r["kind"]
        if kind == "example":
            b = r["baseline_s"]
            base = (
                f"SciPy RK45 script {_ms(b)}, {r['baseline_nfev']:,} RHS calls, "
                f"error {r['baseline_error']:.2g}"
            )
            for key, s in r["sides"].items():
                lo, hi = s["ratio_range"]
                acc = (
                    "equal or better accuracy"
                    if s["equal_or_better_accuracy"]
                    else "**less accurate**"
                )
                lines.append(
                    f"| {w} [{key}: {s['backend']} {s['method']}] | {base} | {_ms(s['whole_s'])}"
                    f", {s['nfev']:,} RHS calls | {_ms(s['kernel_s'])} (whole/kernel "
                    f"{s['overhead_ratio']:.2f}) | {s['error']:.2g} ({acc}) | **{s['ratio']:.0f}x**"
                    f" ({lo:.0f}x..{hi:.0f}x) | >= 150x at equal accuracy |"
                )
        elif kind == "batch":
            s = r["runs_per_s"]
            lines.append(
                f"| {w} | - | **{s['median']:.0f} runs/s** (min {s['min']:.0f}, max "
                f"{s['max']:.0f}), {r['threads']} threads | - | same settings as the Example 2 row "
                f"| - | >= 600 runs/s |"
            )
        elif kind == "sweep":
            share = r["share_of_batch"]
            lines.append(
                f"| {w} | 29 sims/s (before) | **{r['sims_per_s']:.0f} sims/s**, "
                f"{r['simulations']} simulations, {r['wall_s']:.1f} s whole call | - | - | "
                f"{'' if share is None else f'{share:.0%} of the batch rate'} | >= 500 sims/s, "
                ">= 80% of the batch rate |"
            )
        elif kind == "process":
            target = "<= 45 s, peak RSS <= 1 GiB" if "ring" in w else "< 60 s, true outcome"
            if "note" in r:
                lines.append(f"| {w} | - | **{r['note']}** | - | - | - | {target} |")
                continue
            rss = "" if r["peak_rss_mib"] is None else f", peak RSS {r['peak_rss_mib']:.0f} MiB"
            lines.append(
                f"| {w} | - | **{r['wall_s']:.1f} s**{rss}, exit {r['exit_code']}: "
                f"{r['outcome'][:120]} | - | - | - | {target} |"
            )
        elif kind == "cold":
            s = r["wall_s"]
            lines.append(
                f"| {w} | - | **{s['median']:.2f} s** (min {s['min']:.2f}) | - | - | - | < 5 s |"
            )
        elif kind == "compile":
            lines.append(
                f"| {w} | - | cold cache {r['cold_cache_s']:.3g} s, cached "
                f"{r['warm_cache_s']:.3g} s | - | - | - | - |"
            )
        elif kind == "new_plant":
            lines.append(
                f"| {w} | 48 s (+15 s batch) before | **{r['simulate_s']:.2f} s** (+ "
                f"{r['batch_s']:.2f} s batch) | - | - | - | <= 5 s |"
            )
        elif kind == "note":
            lines.append(f"| {w} | - | {r['note']} | - | - | - | - |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats, ring:1000, no sweep")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    a = p.parse_args(argv)
    rows = measure(a.quick, progress=lambda m: print(m, file=sys.stderr))
    print(json.dumps(rows, indent=2) if a.json else table(rows))
    return 0


__all__ = ["measure", "table"]

if __name__ == "__main__":
    raise SystemExit(main())
