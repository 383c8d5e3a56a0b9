"""``resilient-dsc reproduce``: the paper's two examples and Figs. 1-14 into a folder."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "reproduce"
HELP = "reproduce the paper: both examples x 3 controllers, fig01..fig14.png, CSVs, table"
ORDER = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (default out)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")


def main(args: argparse.Namespace) -> int:
    from ..experiments.reproduce import reproduce

    reproduce(args.out, plots=not args.no_plots, progress=lambda m: print(m, flush=True))
    return 0
