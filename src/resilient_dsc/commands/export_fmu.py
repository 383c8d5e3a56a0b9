"""``resilient-dsc export-fmu SCENARIO --out DIR [--subsystem i]``: FMI 2.0 FMUs."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._args import positive

NAME = "export-fmu"
HELP = (
    "write an FMI 2.0 FMU: the closed loop (model exchange), with --subsystem i subsystem i's "
    "sampled-data controller (co-simulation), or with --plant the plant alone (both)"
)
ORDER = 61


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="shipped name (see 'resilient-dsc list') or a .toml path")
    p.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    p.add_argument(
        "--subsystem",
        type=int,
        help="export subsystem i's sampled-data controller (co-simulation FMU) instead of the "
        "closed loop (model-exchange FMU)",
    )
    p.add_argument(
        "--plant",
        action="store_true",
        help="export the plant (1) alone as <name>_plant.fmu: inputs u{i}, outputs x{i}_{j}, "
        "model exchange and co-simulation (docs/fmu-plant.md)",
    )
    p.add_argument(
        "--controller",
        choices=("proposed", "domination", "nonadaptive"),
        help="override every subsystem's controller type",
    )
    p.add_argument(
        "--sample-period",
        type=positive,
        help="controller FMU: sample period Ts (s); default: the scenario's, else 0.001",
    )
    p.add_argument(
        "--fmi-version",
        choices=("2", "3"),
        default="2",
        help="FMI version (default 2; 3 is not generated yet)",
    )


def main(args: argparse.Namespace) -> int:
    from ..fmi import export_fmu

    result = export_fmu(
        args.scenario,
        args.out,
        subsystem=args.subsystem,
        controller=args.controller,
        sample_period=args.sample_period,
        fmi_version=args.fmi_version,
        plant=args.plant,
    )
    print(f"wrote {result.path}")
    if result.note:
        print(f"note: {result.note}")
    return 0
