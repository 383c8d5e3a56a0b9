"""``resilient-dsc realloop-study``: ultimate bound vs sample period and vs u_max."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "realloop-study"
HELP = "both examples x 3 controllers: ultimate bound vs sample period and vs u_max (figures)"
ORDER = 70


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/realloop"),
        help="output folder (default out/realloop)",
    )
    p.add_argument(
        "--from-json",
        action="store_true",
        help="reuse OUT/realloop_study.json: redo only the table and figures",
    )
    p.add_argument("--quick", action="store_true", help="Example 2 only, 5 s horizon")


def main(args: argparse.Namespace) -> int:
    from ..experiments.realloop_study import write_study

    for path in write_study(
        args.out,
        from_json=args.from_json,
        quick=args.quick,
        progress=lambda m: print(m, flush=True),
    ):
        print(f"wrote {path}")
    return 0
