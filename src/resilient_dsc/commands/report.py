"""``resilient-dsc report DIR``: one self-contained ``DIR/report.html`` for an output folder
of ``tune``, ``falsify``, ``sweep`` or ``design`` (figures inline, no network needed)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "report"
HELP = "write DIR/report.html (interactive, offline) for a tune, falsify, sweep or design folder"
ORDER = 47


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", type=Path, help="an output folder of tune, falsify, sweep or design")


def main(args: argparse.Namespace) -> int:
    from ..workflow.html import folder_page

    print(f"wrote {folder_page(args.folder)}")
    return 0
