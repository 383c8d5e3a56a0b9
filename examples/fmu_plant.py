"""Your plant as an FMU: export Example 2's plant, run the controllers around it, compare.

    python examples/fmu_plant.py [--horizon T] [--out DIR]

Writes DIR/example2_plant.fmu (``export-fmu example2 --plant``: inputs u{i}, outputs
x{i}_{j}, Model Exchange and Co-Simulation), copies examples/fmu_plant.toml (the [plant]
scenario) beside it, runs it and the native Example 2 with the same controllers, and prints
the largest differences in y_i and u_i and the wall times (docs/fmu-plant.md).
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from resilient_dsc import export_fmu, load_scenario, simulate

HERE = Path(__file__).parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=5.0)
    parser.add_argument("--out", type=Path, default=Path("out/fmu_plant"))
    args = parser.parse_args()

    built = export_fmu("example2", args.out, plant=True)
    print(f"wrote {built.path}" + (f" ({built.note})" if built.note else ""))
    shutil.copy(HERE / "fmu_plant.toml", args.out / "fmu_plant.toml")
    fmu = load_scenario(args.out / "fmu_plant.toml")
    native = load_scenario("example2")
    settings = dict(horizon=args.horizon, method="RK45", rtol=1e-8, atol=1e-10)
    for label, extra in (("continuous", {}), ("sampled 1 ms", {"sample_period": 1e-3})):
        t0 = time.perf_counter()
        a = simulate(native, **settings, **extra)
        t1 = time.perf_counter()
        b = simulate(fmu, **settings, **extra)
        t2 = time.perf_counter()
        worst = max(
            max(np.abs(a[f"y{i}"] - b[f"y{i}"]).max(), np.abs(a[f"u{i}"] - b[f"u{i}"]).max())
            for i in range(1, 4)
        )
        print(
            f"{label:13s} native {a.status} in {t1 - t0:.2f} s, FMU plant {b.status} in "
            f"{t2 - t1:.2f} s: max |difference| in y_i, u_i = {worst:.2e}"
        )


if __name__ == "__main__":
    main()
