"""Export a scenario as FMUs and run them in FMPy (pip install fmpy).

    python examples/fmu_export.py [SCENARIO] [--horizon T] [--out DIR]

SCENARIO defaults to examples/coupled_oscillators.toml (any shipped name works too).
Writes DIR/<name>.fmu (closed loop, model exchange) and DIR/<name>_controller1.fmu
(subsystem 1's sampled-data controller, co-simulation), simulates the closed-loop FMU with
FMPy's CVode and compares it with resilient-dsc's own simulation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from resilient_dsc import export_fmu, load_scenario, simulate

HERE = Path(__file__).parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(HERE / "coupled_oscillators.toml"))
    parser.add_argument("--horizon", type=float, default=5.0)
    parser.add_argument("--out", type=Path, default=Path("out/fmu"))
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    loop = export_fmu(scenario, args.out)
    ctrl = export_fmu(scenario, args.out, subsystem=1, sample_period=0.001)
    for built in (loop, ctrl):
        print(f"wrote {built.path}" + (f" ({built.note})" if built.note else ""))

    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    for built in (loop, ctrl):
        print(f"{built.path.name}: FMPy validation problems: {validate_fmu(str(built.path))}")
    if loop.note:  # a source-only FMU: FMPy would have to compile it first
        return
    fmu = simulate_fmu(
        str(loop.path),
        stop_time=args.horizon,
        relative_tolerance=1e-10,
        output_interval=scenario.output_step,
    )
    ours = simulate(scenario, backend="reference", horizon=args.horizon, rtol=1e-10, atol=1e-12)
    for name in scenario.plant.state_names():
        diff = np.abs(np.interp(ours.t, fmu["time"], fmu[name]) - ours[name]).max()
        print(f"{name}: max |FMPy CVode - resilient-dsc| = {diff:.2e}")


if __name__ == "__main__":
    main()
