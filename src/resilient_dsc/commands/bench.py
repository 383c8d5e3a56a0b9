"""``resilient-dsc bench [--quick] [--json]``: the performance table, as measured.

Loads ``benchmarks/bench.py`` of the source checkout (the baselines there are plain SciPy
scripts that do not use this package) and prints each figure measured in this one process:
the whole public call (``simulate(...)`` returning its result; the CLI as a separate process)
against its baseline, the kernel time beside it as a breakdown only, and the error of both
sides against a tight reference, with min/median/max over repeats. See docs/performance.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

from ..errors import InputError

NAME = "bench"
HELP = "time the public calls against plain SciPy scripts, at equal accuracy"
ORDER = 90


def benchmarks_dir() -> Path:
    """``benchmarks/`` of the checkout this package runs from (editable install)."""
    return Path(__file__).resolve().parents[3] / "benchmarks"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--quick",
        action="store_true",
        help="a short run: fewer repeats, 200-run batch, ring:1000, no sweep",
    )
    p.add_argument("--json", action="store_true", help="print the measured rows as JSON")


def main(args: argparse.Namespace) -> int:
    path = benchmarks_dir() / "bench.py"
    if not path.is_file():
        raise InputError(
            f"{path}: bench: the benchmark scripts live in the source checkout's benchmarks/ "
            "folder, which this installation does not have; run from a git checkout "
            "(pip install -e .)"
        )
    spec = importlib.util.spec_from_file_location("resilient_dsc_benchmarks", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = mod.measure(args.quick, progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(json.dumps(rows, indent=2) if args.json else mod.table(rows))
    return 0
