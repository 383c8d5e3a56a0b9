"""``resilient-dsc run SCENARIO``: one closed-loop simulation to CSV, JSON and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ..report import summary_table
from ..scenarios import load_scenario
from ..sim import simulate
from ..sim.reference import METHODS
from ._args import positive

NAME = "run"
HELP = "simulate a scenario (shipped name or .toml path); write trajectory.csv, summary.json"
ORDER = 10


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="shipped name (see 'resilient-dsc list') or a .toml path")
    p.add_argument(
        "--controller",
        choices=("proposed", "domination", "nonadaptive"),
        help="override every subsystem's controller type",
    )
    p.add_argument("--horizon", type=positive, help="simulated time T (s)")
    p.add_argument("--output-step", type=positive, help="output grid step (s)")
    p.add_argument("--out", type=Path, help="output folder (default out/run-SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument(
        "--backend",
        choices=("reference", "compiled"),
        default="reference",
        help="reference: SciPy (default); compiled: Numba fast path",
    )
    p.add_argument("--method", choices=tuple(METHODS), help="integrator (default DOP853)")
    p.add_argument("--rtol", type=positive, help="relative tolerance (default 1e-11)")
    p.add_argument("--atol", type=positive, help="absolute tolerance (default 1e-13)")
    p.add_argument("--max-step", type=positive, help="largest integrator step (s)")
    g = p.add_argument_group('real loop (see the README section "Into the real loop")')
    g.add_argument(
        "--sample-period",
        type=positive,
        help="run every controller sampled at this period (s) with ZOH on u",
    )
    g.add_argument("--u-max", type=positive, help="actuator saturation |u_i| <= U_MAX")
    g.add_argument("--quantum", type=positive, help="quantise y_i to multiples of this step")
    g.add_argument("--noise-std", type=float, help="measurement noise std (needs --sample-period)")
    g.add_argument("--noise-seed", type=int, default=0, help="noise seed (subsystem i: seed+i-1)")
    g.add_argument(
        "--noise-kind",
        choices=("white", "colored"),
        default="white",
        help="white, or first-order colored with --noise-tau",
    )
    g.add_argument("--noise-tau", type=positive, help="time constant of colored noise (s)")


def _noise(args: argparse.Namespace) -> dict | None:
    """The ``noise`` table of the --noise-* flags (None without --noise-std)."""
    if args.noise_std is None:
        if args.noise_tau is not None:
            raise InputError("--noise-tau: give --noise-std too")
        return None
    table = {"std": args.noise_std, "seed": args.noise_seed, "kind": args.noise_kind}
    if args.noise_tau is not None:
        table["tau"] = args.noise_tau
    return table


def main(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    out = args.out or Path("out") / f"run-{scenario.name}"
    try:
        result = simulate(
            scenario,
            controller=args.controller,
            horizon=args.horizon,
            output_step=args.output_step,
            backend=args.backend,
            method=args.method,
            rtol=args.rtol,
            atol=args.atol,
            max_step=args.max_step,
            sample_period=args.sample_period,
            u_max=args.u_max,
            quantum=args.quantum,
            noise=_noise(args),
        )
    except InputError:
        raise  # already names the file
    except ValueError as exc:
        raise InputError(f"{scenario.source}: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    result.to_csv(out / "trajectory.csv")
    result.write_summary(out / "summary.json")
    if not args.no_plots:
        from ..plots import plot_run

        plot_run(result, out)
    print(summary_table([result]))
    s = result.stats
    print(
        f"{s['method']} rtol={s['rtol']:g} atol={s['atol']:g}: {s['steps']} steps, "
        f"{s['nfev']} RHS calls, {s['wall_s']:.2f} s; wrote {out}/"
    )
    if "realloop" in result.info:
        print(f"real loop: {result.info['realloop']}")
    result.raise_for_status()
    return 0
