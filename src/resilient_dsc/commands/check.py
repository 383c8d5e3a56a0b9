"""``resilient-dsc check SCENARIO``: what Theorem 1, A2 and A3 say about a scenario's gains."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import InputError
from ..scenarios import load_scenario
from ._args import positive, positive_int

NAME = "check"
HELP = (
    "design assistant: observer, omega_1/omega_2, Theorem 1 conditions, A2 and A3 checks "
    "(--suggest writes gains that meet the conditions)"
)
ORDER = 20


def _u_max(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or a comma list (one per subsystem), got {text!r}"
        ) from None
    if not all(v >= 0 and v < float("inf") for v in vals):
        raise argparse.ArgumentTypeError(f"values must be finite and >= 0, got {text!r}")
    return vals


def _box_entry(text: str) -> tuple[str, tuple[float, float]]:
    name, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(":")
    try:
        if not (sep and sep2):
            raise ValueError
        return name.strip(), (float(lo), float(hi))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=LO:HI (e.g. x1_1=-2:2 or t=0:5), got {text!r}"
        ) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="shipped name (see 'resilient-dsc list') or a .toml path")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument(
        "--suggest",
        type=Path,
        metavar="OUT.toml",
        help="write a scenario whose gains meet the evaluable Theorem 1 conditions",
    )
    p.add_argument(
        "--margin",
        type=positive,
        default=1.0,
        help="margin D* = alpha* = kappa* used by --suggest (default 1)",
    )
    p.add_argument(
        "--samples",
        type=positive_int,
        default=4096,
        help="Sobol samples per psi_i,m for the A2 estimate (default 4096)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the Sobol sequence (default 0)")
    p.add_argument(
        "--starts",
        type=positive_int,
        default=8,
        help="local maximisations per psi_i,m from the worst samples (default 8)",
    )
    p.add_argument(
        "--u-max",
        type=_u_max,
        metavar="U[,U2,...]",
        help="|u_i| range of the A2 box (one value, or one per subsystem); default: "
        "max |u_i| of one simulation of the scenario",
    )
    p.add_argument(
        "--box",
        type=_box_entry,
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="override one variable's range in the A2 box (repeatable)",
    )


def main(args: argparse.Namespace) -> int:
    from ..theory import check, format_report, suggest_gains, write_scenario

    scenario = load_scenario(args.scenario)
    u_max = args.u_max
    if u_max is not None and len(u_max) == 1:
        u_max = u_max * scenario.N
    if u_max is not None and len(u_max) != scenario.N:
        raise InputError(
            f"{scenario.source}: --u-max: give 1 or N = {scenario.N} values, got {len(u_max)}"
        )

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    report = check(
        scenario,
        samples=args.samples,
        seed=args.seed,
        starts=args.starts,
        u_max=u_max,
        box=dict(args.box) or None,
        progress=progress,
    )
    suggestion = None
    if args.suggest is not None:
        suggestion = suggest_gains(scenario, report, star=args.margin)
        umax = ",".join(f"{report.box[f'u{i}'][1]:.6g}" for i in range(1, scenario.N + 1))
        header = (
            f"Suggested by: resilient-dsc check {args.scenario} --suggest {args.suggest}\n"
            f"{suggestion.describe()}\n"
            f"Re-check on the same A2 box: resilient-dsc check {args.suggest} --u-max {umax}"
        )
        try:
            write_scenario(suggestion.scenario, args.suggest, header)
        except OSError as exc:
            raise InputError(f"{args.suggest}: file: cannot be written: {exc}") from None
    if args.json:
        out = report.to_dict()
        if suggestion is not None:
            out["suggestion"] = {
                "path": str(args.suggest),
                "margin": suggestion.star,
                "changes": [
                    {"index": i, "field": f, "old": o, "new": n}
                    for i, f, o, n in suggestion.changes
                ],
            }
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        print(format_report(report, colour=sys.stdout.isatty()))
        if suggestion is not None:
            print()
            print(f"wrote {args.suggest}")
            print(suggestion.describe())
            print(
                f"re-check it on the same A2 box: resilient-dsc check {args.suggest} --u-max {umax}"
            )
    return 0
