"""``resilient-dsc sweep SWEEP.toml --out DIR``: a robustness sweep on Dask, resumable."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from ._args import add_cluster_arguments, runner_options

NAME = "sweep"
HELP = "run a sweep spec (TOML) on a local Dask cluster or a scheduler; resumable"
ORDER = 40


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", type=Path, help="sweep spec (.toml), e.g. sweeps/example2_phi.toml")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder (results.parquet/, sweep.json, figures); rerun to resume",
    )
    add_cluster_arguments(p)
    p.add_argument(
        "--in-process",
        action="store_true",
        help="no Dask: the same tasks one after the other here, each compiled batch over all "
        "cores (no cluster start-up or warm-up; no isolation from a crashing run)",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="rerun exactly the failed rows of --out (their new rows replace them); the spec "
        "may then change method, rtol, atol, max_step, max_nfev",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the maps and boundary figure")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from ..sweeps import sweep
    from ..sweeps.store import read_meta

    table = sweep(
        args.spec,
        retry_failed=args.retry_failed,
        out=args.out,
        **runner_options(args),
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    counts = Counter(zip(table["controller"].to_pylist(), table["status"].to_pylist(), strict=True))
    meta = read_meta(args.out) or {}
    print(
        f"{table.num_rows} rows in {args.out / 'results.parquet'} "
        f"(backend {meta.get('backend')}, domination L = {meta.get('domination_L')})"
    )
    for controller in dict.fromkeys(table["controller"].to_pylist()):
        parts = ", ".join(
            f"{s} {counts[(controller, s)]}"
            for s in ("stable", "unstable", "diverged", "failed")
            if counts[(controller, s)]
        )
        print(f"  {controller:12s} {parts}")
    sessions = meta.get("sessions") or []
    if sessions and sessions[-1].get("runs_per_s"):
        s = sessions[-1]
        where = "thread(s) in process" if s.get("in_process") else "worker(s)"
        print(
            f"last session: {s['todo_rows']} rows in {s['wall_s']:.1f} s on {s['workers']} "
            f"{where}: {s['runs_per_s']:.2f} runs/s ({s['rows_per_s']:.2f} rows/s)"
        )
    sys.stdout.flush()
    return 0
