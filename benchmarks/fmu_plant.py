"""Cost of a plant FMU: Example 2's plant exported with ``export-fmu --plant`` against the same
plant native (docs/fmu-plant.md), one process, warm (compiled code cached and loaded first).

    python benchmarks/fmu_plant.py

Prints the wall time of the whole public ``simulate`` call (best of 3) for the native compiled
engine, the FMU plant's compiled whole run, the FMU plant on SciPy with the Python right-hand
side, and the native reference path, all RK45 rtol 1e-6 atol 1e-9 over 20 s (the same 6,956
right-hand-side calls), the agreement, the cost of the FMI calls of one evaluation, and the
load average.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from resilient_dsc import export_fmu, load_scenario, simulate
from resilient_dsc.fmuplant.instance import FmuInstance

ROOT = Path(__file__).resolve().parents[1]


def best(f, n=3):
    out = []
    for _ in range(n):
        t = time.perf_counter()
        r = f()
        out.append(time.perf_counter() - t)
    return min(out), r


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="rdsc-fmu-bench-"))
    export_fmu("example2", tmp, plant=True)
    shutil.copy(ROOT / "examples" / "fmu_plant.toml", tmp)
    fmu = load_scenario(tmp / "fmu_plant.toml")
    nat = load_scenario("example2")
    kw = dict(method="RK45", rtol=1e-6, atol=1e-9, horizon=20.0)
    simulate(nat, backend="compiled", **kw)  # load the compiled code
    simulate(fmu, backend="compiled", **{**kw, "horizon": 0.1})
    tc, rc = best(lambda: simulate(nat, backend="compiled", **kw))
    tf, rf = best(lambda: simulate(fmu, backend="compiled", **kw))
    tp, rp = best(lambda: simulate(fmu, backend="reference", **kw), 1)
    tr, rr = best(lambda: simulate(nat, backend="reference", **kw), 1)
    print(f"native compiled      {tc * 1e3:8.1f} ms  nfev {rc.stats['nfev']}")
    print(f"FMU compiled         {tf * 1e3:8.1f} ms  nfev {rf.stats['nfev']}  {tf / tc:.1f}x")
    print(f"FMU SciPy + Python   {tp * 1e3:8.1f} ms  nfev {rp.stats['nfev']}  {tp / tc:.1f}x")
    print(f"native reference     {tr * 1e3:8.1f} ms  nfev {rr.stats['nfev']}  {tr / tc:.1f}x")
    worst = max(
        max(np.abs(rc[f"y{i}"] - rf[f"y{i}"]).max(), np.abs(rc[f"u{i}"] - rf[f"u{i}"]).max())
        for i in (1, 2, 3)
    )
    print(f"max |y_i, u_i difference| FMU compiled vs native compiled: {worst:.2e}")
    with FmuInstance(fmu.plant_fmu) as inst:
        x, u, n = inst.x0.copy(), [0.1, 0.2, 0.3], 20000
        t = time.perf_counter()
        for _ in range(n):
            inst.outputs_at(0.1, x)
            inst.derivatives(u)
        per = (time.perf_counter() - t) / n * 1e6
        print(f"FMI calls of one evaluation through ctypes: {per:.1f} us")
    print("load average:", " ".join(f"{v:.2f}" for v in os.getloadavg()))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
