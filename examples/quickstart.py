"""Quick start: your own scenario, three controllers, the metrics and one figure.

    python examples/quickstart.py [SCENARIO] [--horizon T] [--out DIR]

SCENARIO defaults to examples/coupled_oscillators.toml (any shipped name works too).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from resilient_dsc import check, load_scenario, simulate
from resilient_dsc.plots import plot_states, save_figure
from resilient_dsc.report import summary_table

HERE = Path(__file__).parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(HERE / "coupled_oscillators.toml"))
    parser.add_argument("--horizon", type=float, default=None)
    parser.add_argument("--out", type=Path, default=Path("out/quickstart"))
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    report = check(scenario, samples=1024)  # what Theorem 1 does and does not cover
    print("all sufficient conditions hold:", report.all_hold)

    runs = {}
    for controller in ("proposed", "nonadaptive", "domination"):
        runs[controller] = simulate(scenario, controller=controller, horizon=args.horizon)
        print(f"{controller:12s} {runs[controller].message}")
    print(summary_table(runs.values()))

    args.out.mkdir(parents=True, exist_ok=True)
    for i in range(1, scenario.N + 1):
        path = save_figure(plot_states(runs, i), args.out / f"states_{i}.png")
        print("wrote", path)


if __name__ == "__main__":
    main()
