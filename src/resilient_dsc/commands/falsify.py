"""``resilient-dsc falsify SPEC.toml --out DIR``: search for the profile that breaks a design.

Exit codes: 0 no trial violated the requirement (the margin is printed), 4 a violation was
found (``DIR/worst.toml`` reproduces it), 2 bad input, 130 interrupted (resumable).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import add_cluster_arguments, positive_int, runner_options

NAME = "falsify"
HELP = (
    "search the uncertainty box for the profile that breaks a design (Optuna); write "
    "worst.toml; exit 4 if a violation is found"
)
ORDER = 46


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "exit codes: 0 no violation found within the trials, 4 violation found "
        "(DIR/worst.toml reproduces it), 2 bad input, 130 interrupted (rerun to resume)"
    )
    p.add_argument(
        "spec", type=Path, help="falsify spec (.toml), e.g. tuning/falsify_example2_domination.toml"
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder (study.journal, report.md/json, worst.toml, figures); rerun to resume",
    )
    add_cluster_arguments(p)
    p.add_argument(
        "--in-process",
        action="store_true",
        help="no Dask: each round of trials is one compiled batch over all cores",
    )
    p.add_argument(
        "--trials", type=positive_int, help="trials to reach (overrides the spec; resumes)"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from ..falsification import EXIT_VIOLATION, falsify, load_falsify_spec

    spec = load_falsify_spec(args.spec)
    res = falsify(
        spec,
        out=args.out,
        **runner_options(args),
        trials=args.trials,
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    r = res.report
    print(f"{res.trials} trials in {args.out}; search {r['search_wall_s']:.1f} s in total")
    w = res.worst
    if w is not None:
        axes = ", ".join(f"{k} = {v:.4g}" for k, v in w["params"].items())
        m = w["metrics"]
        print(
            f"worst: trial {w['index']}: {axes}: {m.get('status')}, ultimate bound "
            f"{_g(m.get('ultimate_bound'))}, peak |u| {_g(m.get('max_abs_u'))}"
            + (f", robustness {_g(m.get('robustness'))}" if "robustness" in m else "")
        )
        rep = r.get("reproduced") or {}
        print(
            f"wrote {res.worst_path} (resilient-dsc run {res.worst_path}: ultimate bound "
            f"{_g(rep.get('ultimate_bound'))}, reproduces: {'yes' if rep.get('agrees') else 'no'})"
        )
    if res.violated:
        print(
            f"violation found: first at trial {res.first_violation}; margin {res.margin:+.4g} "
            f"{r.get('margin_units', 'decades')} (exit 4)"
        )
        sys.stdout.flush()
        return EXIT_VIOLATION
    units = r.get("margin_units", "decades")
    print(f"no violation found in {res.trials} trials; margin {_g(res.margin)} {units}")
    sys.stdout.flush()
    return 0


def _g(v) -> str:
    return "-" if v is None else f"{v:.4g}"
