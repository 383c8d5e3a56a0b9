"""``resilient-dsc tune TUNE.toml --out DIR``: robust gain tuning, resumable.

Exit codes: 0 the chosen gains passed validation (``DIR/tuned.toml``) or nothing was
validated, 5 they FAILED validation (``DIR/failed-validation.toml``, never ``tuned.toml``),
2 bad input, 130 interrupted (resumable).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import add_cluster_arguments, positive_int, runner_options

NAME = "tune"
HELP = "tune controller gains over an uncertainty set (Optuna); validate; write tuned.toml"
ORDER = 45
EXIT_FAILED_VALIDATION = 5


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "exit codes: 0 the chosen gains passed validation (tuned.toml), 5 they failed it "
        "(failed-validation.toml, no tuned.toml), 2 bad input, 130 interrupted (rerun to resume)"
    )
    p.add_argument("spec", type=Path, help="tuning spec (.toml), e.g. tuning/example2.toml")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output folder (study.journal, report.md/json, figures, tuned.toml); rerun to resume",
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
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="rerun exactly the failed trials (evaluation errors, integrator failures) first",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from ..robust_tune import tune
    from ..tuning import load_tune_spec

    spec = load_tune_spec(args.spec)
    res = tune(
        spec,
        out=args.out,
        **runner_options(args),
        trials=args.trials,
        retry_failed=args.retry_failed,
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    r = res.report
    print(
        f"{res.trials} trials ({res.feasible} feasible) in {args.out}; search "
        f"{r['search_wall_s']:.1f} s in total"
    )
    if r.get("chosen") is None:
        print(r.get("note", "no feasible trial"))
    else:
        params = ", ".join(f"{k} = {v:.4g}" for k, v in r["chosen"]["params"].items())
        print(f"chosen trial #{r['chosen']['trial']}: {params}")
    for row in r.get("validation", []):
        print(
            f"  {row['gains']:16s} not stable {row['not_stable']}/{row['runs']}, worst bound "
            f"{_g(row['worst_ultimate_bound'])}, worst peak |u| {_g(row['worst_max_abs_u'])}, "
            f"mean IAE {_g(row['mean_iae_x1'])}"
        )
    for fr in r.get("falsify_rounds", []):
        if "folder" in fr:
            found = (
                f"violated ({fr['violating_trials']} trials), worst bound "
                f"{_g(fr['worst_ultimate_bound'])}"
                if fr["violated"]
                else f"nothing found, margin {_g(fr['margin'])} {fr.get('margin_units', 'decades')}"
            )
            print(f"  falsify round {fr['round']} (trial #{fr['trial']}): {found}")
    v = r.get("verdict")
    if v is not None:
        print(
            f"held-out: {v['failures']} of {v['runs']} runs break the constraints; 95% upper "
            f"bound on the failure rate {v['failure_rate_upper_bound']:.3g} "
            f"({v['runs_needed_for_target']} held-out runs with no further failure would bring "
            "it under 1%)"
        )
    if res.failed_path is not None and res.passed is False:
        print(
            f"FAILED validation: {v['failures']} of {v['runs']} held-out profiles break the "
            f"constraints; wrote {res.failed_path}, not tuned.toml (exit "
            f"{EXIT_FAILED_VALIDATION})"
        )
        sys.stdout.flush()
        return EXIT_FAILED_VALIDATION
    if res.tuned_path is not None:
        print(f"wrote {res.tuned_path} (check it: resilient-dsc check {res.tuned_path})")
    if res.start_stands:
        why = r["start_comparison"]["why"]
        print(
            f"the starting gains stand (tuned.toml holds them, not trial #"
            f"{r['chosen']['trial']}): {why}"
        )
    sys.stdout.flush()
    return 0


def _g(v) -> str:
    return "-" if v is None else f"{v:.4g}"
