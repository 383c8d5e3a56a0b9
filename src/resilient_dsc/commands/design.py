"""``resilient-dsc design PLANT.toml --out DIR``: from a plant to trusted gains in one command.

Starting gains from the plant, tune with the falsifier in the loop, the held-out verdict, the
C99 controllers and FMUs, a robustness map and ``DIR/report.html`` (docs/design-workflow.md).

Exit codes: 0 the design holds on the held-out profiles (``DIR/tuned.toml``), 5 it does not
(no ``tuned.toml``), 2 bad input, 130 interrupted (rerun the same command to resume).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import positive

NAME = "design"
HELP = (
    "design gains for a plant (controller tables optional): starting gains, tune + falsify, "
    "held-out verdict, C99/FMU exports, report.html"
)
ORDER = 44


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..workflow.pipeline import BUDGETS, DEFAULT_BOUND, DEFAULT_BUDGET

    p.epilog = (
        "exit codes: 0 the design holds on the held-out profiles (tuned.toml), 5 it does not "
        "(no tuned.toml), 2 bad input, 130 interrupted (rerun to resume)"
    )
    p.add_argument("plant", help="plant file (.toml; [subsystems.controller] optional)")
    p.add_argument("--out", type=Path, required=True, help="output folder; rerun to resume")
    p.add_argument(
        "--bound",
        type=positive,
        help=f"ultimate bound every run must end below (default {DEFAULT_BOUND:g})",
    )
    p.add_argument(
        "--requirement", metavar="STL", help="an STL requirement (tune's [constraints] stl)"
    )
    p.add_argument(
        "--u-max", type=positive, help="bound on every |u_i|: the A2 box and a constraint"
    )
    p.add_argument(
        "--budget",
        help=f"preset ({', '.join(BUDGETS)}; default {DEFAULT_BUDGET}) and/or key=value "
        "overrides, e.g. quick,validation=200",
    )
    p.add_argument(
        "--uncertainty",
        type=Path,
        help="a TOML file with an [uncertainty] table (tune-spec axes); default: around the "
        "plant's own phi_i",
    )
    p.add_argument("--no-exports", action="store_true", help="skip the C99 and FMU exports")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def main(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..scenarios.schema import read_toml_file
    from ..workflow.pipeline import EXIT_NOT_HELD, design

    unc = None
    if args.uncertainty is not None:
        data = read_toml_file(args.uncertainty)
        unc = data.get("uncertainty")
        if not isinstance(unc, dict):
            raise InputError(f"{args.uncertainty}: uncertainty: missing: an [uncertainty] table")
    res = design(
        args.plant,
        out=args.out,
        bound=args.bound,
        requirement=args.requirement,
        u_max=args.u_max,
        budget=args.budget,
        uncertainty=unc,
        progress=not args.quiet,
        exports=not args.no_exports,
    )
    v = res.verdict
    t = res.timings
    print(
        "time: "
        + ", ".join(f"{k} {t[k]:.1f} s" for k in ("start", "tune", "exports", "map", "report"))
        + f"; total {t['total']:.1f} s"
    )
    print(f"report: {res.report_path}")
    if v is None:
        print(f"no gains to validate; the design does not hold (exit {EXIT_NOT_HELD})")
        return EXIT_NOT_HELD
    line = (
        f"held-out: {v['failures']} of {v['runs']} runs break the constraints; 95% upper bound "
        f"on the failure rate {v['failure_rate_upper_bound']:.3g}"
    )
    print(line)
    if not res.holds:
        print(
            f"the design does not hold on the held-out profiles: no tuned.toml (exit "
            f"{EXIT_NOT_HELD})"
        )
        sys.stdout.flush()
        return EXIT_NOT_HELD
    stands = ""
    if res.start_stands:
        why = res.summary["start_comparison"]["why"]
        stands = f" (the starting gains stand, the search found nothing better: {why})"

    print(f"the design holds: wrote {res.tuned_path}{stands}")
    sys.stdout.flush()
    return 0
