"""``resilient-dsc export-c SCENARIO --subsystem i --out DIR``: C99 controller for deployment."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._args import positive

NAME = "export-c"
HELP = "write a dependency-free C99 controller_i.c/.h (sampled-data law of subsystem i)"
ORDER = 60


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="shipped name (see 'resilient-dsc list') or a .toml path")
    p.add_argument("--subsystem", type=int, required=True, help="subsystem number i (1-based)")
    p.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    p.add_argument(
        "--sample-period",
        type=positive,
        help="Ts baked into the code (s); default: the scenario's, else 0.001",
    )
    p.add_argument(
        "--controller",
        choices=("proposed", "domination", "nonadaptive"),
        help="override the subsystem's controller type",
    )


def main(args: argparse.Namespace) -> int:
    from ..export_c import export_c

    paths = export_c(
        args.scenario,
        args.subsystem,
        args.out,
        sample_period=args.sample_period,
        controller=args.controller,
    )
    for path in paths:
        print(f"wrote {path}")
    return 0
