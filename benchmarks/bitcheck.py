"""Bit-identity check of the compiled engine: save every signal and counter, compare later.

A refactor of the engine (its sources, the contract, the Python callers) must leave every
result bit for bit as it was. This script runs a fixed set of compiled runs — Example 2 with
each compiled method, the benchmark plant ``user3x3``, a short Example 1, a run split into
pieces (``progress``), a run cut by its RHS budget, a ``simulate_batch`` of a few points and
the real loop (sampled data with saturation and faults; continuous time with saturation and
a fault) — and saves every signal array, the time grid, the per-subsystem metrics and the
counters (nfev, steps, rejected, jacobians, switches, status) to one ``.npz``.

    python benchmarks/bitcheck.py save before.npz      # on the untouched tree
    python benchmarks/bitcheck.py save after.npz       # after the change
    python benchmarks/bitcheck.py compare before.npz after.npz

``compare`` prints how many arrays it compared and every one that differs (NaN equals NaN;
dtype, shape and bytes must match) and exits 1 on any difference. The first run of a changed
engine compiles it (minutes on a busy 2-core machine); set ``RESILIENT_DSC_CACHE`` to keep
that cache apart.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
HORIZON = 2.0  #: seconds of every continuous run (Example 1: 0.5 s)
METHODS = ("RK23", "RK45", "DOP853", "ROS34PW2", "LSODA")
COUNTERS = ("nfev", "steps", "rejected", "jacobians", "switches")

FAULTS = {
    "step_width": {"type": "step", "time": 0.1, "value": 0.5, "width": 0.05},
    "ramp": {"type": "ramp", "time": 0.05, "rate": 2.0, "floor": 0.6},
    "dropout": {
        "type": "dropout",
        "time": 0.05,
        "period": 0.1,
        "duration": 0.03,
        "floor": 0.2,
        "width": 0.01,
    },
}


def _with_fault(fault: dict, **top):
    import copy
    import tomllib
    from importlib import resources

    from resilient_dsc.scenarios.schema import scenario_from_dict

    text = resources.files("resilient_dsc.scenarios").joinpath("data/example2.toml").read_text()
    data = copy.deepcopy(tomllib.loads(text))
    data["subsystems"][0]["fault"] = fault
    data.update(top)
    return scenario_from_dict(data, source="example2+fault")


def _value(v) -> np.ndarray:
    """A metric as an array (None: NaN; strings kept as strings)."""
    if v is None:
        return np.asarray(np.nan)
    return np.asarray(v if isinstance(v, str) else float(v))


def _put(out: dict, key: str, result) -> None:
    """Every array and counter of one result under ``key/...``."""
    out[f"{key}/t"] = np.asarray(result.t)
    for name, col in result.signals.items():
        out[f"{key}/sig/{name}"] = np.asarray(col)
    stats = result.stats
    counters = [float(stats.get(c, -1)) for c in COUNTERS]
    out[f"{key}/counters"] = np.asarray(counters)
    out[f"{key}/status"] = np.asarray(result.status)
    fail = result.failure or {}
    out[f"{key}/failure"] = np.asarray(
        [float(fail.get(k) if fail.get(k) is not None else np.nan) for k in ("time", "value")]
    )
    out[f"{key}/cause"] = np.asarray(str(fail.get("cause")))
    if result.metrics is not None:
        for i, m in enumerate(result.metrics):
            for k, v in m.items():
                out[f"{key}/metrics/{i}/{k}"] = _value(v)


def collect() -> dict[str, np.ndarray]:
    from resilient_dsc import load_scenario, simulate, simulate_batch

    out: dict[str, np.ndarray] = {}
    c = {"backend": "compiled"}
    for method in METHODS:
        _put(out, f"ex2/{method}", simulate("example2", horizon=HORIZON, method=method, **c))
    user = load_scenario(str(ROOT / "data" / "user3x3.toml"))
    _put(out, "user3x3/RK45", simulate(user, horizon=HORIZON, method="RK45", **c))
    _put(out, "user3x3/LSODA", simulate(user, horizon=HORIZON, method="LSODA", **c))
    _put(out, "ex1/RK45", simulate("example1", horizon=0.5, method="RK45", rtol=1e-6, **c))
    _put(out, "ex1/ROS34PW2", simulate("example1", horizon=0.5, method="ROS34PW2", **c))
    ticks: list[tuple[float, float, int]] = []
    for method in ("RK45", "ROS34PW2", "LSODA"):
        split = simulate(
            "example2", horizon=HORIZON, method=method, progress=lambda *a: ticks.append(a), **c
        )
        _put(out, f"split/{method}", split)
    _put(out, "budget/RK45", simulate("example2", horizon=HORIZON, max_nfev=800, **c))
    _put(
        out,
        "budget/LSODA",
        simulate("example2", horizon=HORIZON, max_nfev=500, method="LSODA", **c),
    )
    _put(out, "diverged/RK45", simulate("example2", horizon=HORIZON, divergence_bound=1.2, **c))
    variations = [
        {},
        {"x0_scale": 1.5},
        {"phi_amplitude": 0.3},
        {"x0_scale": 0.5, "phi_amplitude": 0.1},
        {"phi_sine": {"amplitude": 0.4, "frequency": 3.0, "phase": [0.0, 1.0, 2.0]}},
        {"x0_scale": 1.2, "phi_sine": {"amplitude": 0.6, "frequency": 15.0, "phase": 0.5}},
    ]
    for method in ("RK45", "ROS34PW2", "LSODA"):
        rows = simulate_batch("example2", variations, horizon=HORIZON, method=method)
        for r, row in enumerate(rows):
            flat = {**row, **{f"stats/{k}": v for k, v in row["stats"].items()}}
            for i, sub in enumerate(row["subsystems"]):
                flat.update({f"sub/{i}/{k}": v for k, v in sub.items()})
            for k, v in (row["failure"] or {}).items():
                flat[f"failure/{k}"] = v
            for k, v in sorted(flat.items()):
                if isinstance(v, int | float | str | np.floating | np.integer) or v is None:
                    out[f"batch/{method}/{r}/{k}"] = _value(v)
    _put(out, "sampled", simulate("example2", horizon=0.3, sample_period=0.005, u_max=20, **c))
    for name, fault in FAULTS.items():
        sc = _with_fault(fault, sample_period=0.002)
        _put(out, f"sampled_fault/{name}", simulate(sc, horizon=0.3, **c))
        ref = simulate(sc, horizon=0.3, backend="reference")
        _put(out, f"sampled_fault_ref/{name}", ref)
    _put(out, "device/sat", simulate("example2", horizon=0.5, u_max=5.0, **c))
    dev = simulate(_with_fault(FAULTS["ramp"]), horizon=0.5, u_max=20.0, **c)
    _put(out, "device/ramp", dev)
    return out


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    bad = sorted(set(a.files) ^ set(b.files))
    for k in bad:
        print("only in one file:", k)
    same = 0
    for k in sorted(set(a.files) & set(b.files)):
        x, y = a[k], b[k]
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            print("differs:", k)
            bad.append(k)
        else:
            same += 1
    print(f"{same} arrays bit-identical, {len(bad)} different or missing")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("path")
    c = sub.add_parser("compare")
    c.add_argument("before")
    c.add_argument("after")
    args = p.parse_args(argv)
    if args.cmd == "compare":
        return compare(args.before, args.after)
    import resilient_dsc

    out = collect()
    np.savez(args.path, **out)
    print(f"{len(out)} arrays from {resilient_dsc.__file__} -> {args.path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
