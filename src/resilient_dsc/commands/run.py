"""``resilient-dsc run SCENARIO``: one closed-loop simulation to CSV, JSON and figures.

Large closed loops (``ring:10000``) stay cheap: above :data:`FULL_VALUES` trajectory values the
run stores only a default selection of signals (see :func:`default_signals`) unless
``--signals`` names them, the metrics of every subsystem still go to ``summary.json``
(computed in compiled code), and a trajectory above :data:`CSV_VALUES` values is written as
Parquet instead of CSV; each choice is said on stderr.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ..errors import InputError
from ..front import simulate
from ..integrators import method_names, only_on
from ..report import summary_table
from ..scenarios import load_scenario
from ._args import positive

NAME = "run"
HELP = "simulate a scenario (shipped name or .toml path); write trajectory.csv, summary.json"
ORDER = 10

FULL_VALUES = 10_000_000  #: above this many trajectory values (rows x signals): a selection
CSV_VALUES = 2_000_000  #: above this many values the trajectory is Parquet, not CSV
KEEP_ALL_X1_U = 50_000_000  #: store every x_{i,1}, u_i (to pick the worst) up to this many
FIRST_SUBSYSTEMS = 3  #: subsystems always in the default selection
EXIT_VIOLATION = 4  #: exit code when --requirement is violated (as falsify's)
TABLE_ROWS = 20  #: above this many subsystems the printed table shows a selection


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
        help="reference: SciPy; compiled: Numba fast path (default: simulate's choice)",
    )
    p.add_argument(
        "--signals",
        help="comma-separated signals to store, e.g. x1_1,u1,Pihat2 (default: all, or a "
        "selection for large closed loops); needs the compiled backend",
    )
    p.add_argument(
        "--format",
        choices=("auto", "csv", "parquet"),
        default="auto",
        help=f"trajectory file format (auto: Parquet above {CSV_VALUES:,} values)",
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        help="integrator (default: chosen automatically, see stats.choice in summary.json; "
        f"compiled backend only: {', '.join(only_on('compiled'))}; "
        f"reference only: {', '.join(only_on('reference'))}; see docs/methods.md)",
    )
    p.add_argument(
        "--requirement",
        metavar="FORMULA",
        help="an STL formula over the run's signals, e.g. "
        "'eventually[0:3](always(abs(x1_1) < 0.01))' (docs/requirements.md): its robustness "
        "goes to summary.json and the exit code is 4 when it is violated",
    )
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


def _note(text: str) -> None:
    print(f"run: {text}", file=sys.stderr, flush=True)


def default_signals(scenario, rows: int) -> tuple[list[str] | None, bool]:
    """``(signals, pick_worst)`` for a run of ``rows`` output rows: ``(None, False)`` (all)
    when the full trajectory has at most :data:`FULL_VALUES` values; else x_{i,1} and u_i of
    the first :data:`FIRST_SUBSYSTEMS` subsystems, and (``pick_worst``) every x_{i,1}, u_i
    so that the worst subsystem's can be kept after the run."""
    from ..control import ProposedGains

    N = scenario.N
    plant = sum(scenario.orders)
    ctrl = sum(
        2 * n if isinstance(s.controller, ProposedGains) else n
        for n, s in zip(scenario.orders, scenario.subsystems, strict=True)
    )
    if rows * (plant + ctrl + 3 * N) <= FULL_VALUES:
        return None, False
    if rows * 2 * N <= KEEP_ALL_X1_U:
        return [f"x{i}_1" for i in range(1, N + 1)] + [f"u{i}" for i in range(1, N + 1)], True
    first = range(1, min(N, FIRST_SUBSYSTEMS) + 1)
    return [f"x{i}_1" for i in first] + [f"u{i}" for i in first], False


def worst_subsystem(result) -> int:
    """The failing subsystem, else the one with the largest ultimate bound (1-based)."""
    if result.failure and result.failure.get("subsystem"):
        return int(result.failure["subsystem"])
    rows = result.summary()
    key = [
        (-1.0 if r["ultimate_bound"] != r["ultimate_bound"] else 0.0, r["ultimate_bound"])
        for r in rows
    ]
    return max(range(len(rows)), key=lambda k: key[k]) + 1


def keep_signals(result, names: list[str]):
    """``result`` with only ``names`` among its signals (metrics of all subsystems kept)."""
    return replace(result, signals={n: result.signals[n] for n in names if n in result.signals})


def write_parquet(result, path: Path) -> Path:
    """``t`` and the stored signals (CSV column order) as one Parquet table, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .._atomic import atomic_path

    names = result.names
    table = pa.table({"t": result.t, **{n: result.signals[n] for n in names}})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def print_summary(result) -> None:
    """The summary table; for many subsystems the first few and the five worst."""
    rows = result.summary()
    if len(rows) <= TABLE_ROWS:
        print(summary_table([result]))
        return
    order = sorted(range(len(rows)), key=lambda k: -(rows[k]["ultimate_bound"] or 0.0))
    pick = sorted(set(range(FIRST_SUBSYSTEMS)) | set(order[:5]))
    shown = replace(result, metrics=tuple(rows[k] for k in pick))
    print(summary_table([shown]))
    ok = sum(1 for r in rows if r["settling_time"] is not None)
    print(
        f"({len(pick)} of {len(rows)} subsystems shown: the first {FIRST_SUBSYSTEMS} and the "
        f"5 largest ultimate bounds; {ok} of {len(rows)} settled; all in summary.json)"
    )


def main(args: argparse.Namespace) -> int:
    from ..sim.simulate import output_grid

    scenario = load_scenario(args.scenario)
    out = args.out or Path("out") / f"run-{scenario.name}"
    T = args.horizon if args.horizon is not None else scenario.horizon
    h = args.output_step if args.output_step is not None else scenario.output_step
    rows = output_grid(T, h).size if 0 < h <= T else 1
    pick_worst = False
    if args.signals is not None:
        signals = [s.strip() for s in args.signals.split(",") if s.strip()]
        if not signals:
            raise InputError("--signals: give at least one signal name, e.g. x1_1,u1")
    else:
        signals, pick_worst = default_signals(scenario, rows)
        if signals is not None:
            first = min(scenario.N, FIRST_SUBSYSTEMS)
            _note(
                f"{scenario.N} subsystems x {rows} rows is too large a trajectory to store "
                f"whole: keeping x_i1 and u_i of subsystems 1..{first}"
                + (" and of the worst subsystem" if pick_worst else "")
                + "; metrics of every subsystem go to summary.json (choose with --signals)"
            )
    requirement = _requirement(args, scenario)
    backend = {} if args.backend is None else {"backend": args.backend}
    if signals is not None and args.backend is None:
        backend = {"backend": "compiled"}
    if signals is not None and args.backend == "reference":
        raise InputError("--signals: storing a selection of signals needs --backend compiled")
    try:
        result = simulate(
            scenario,
            controller=args.controller,
            horizon=args.horizon,
            output_step=args.output_step,
            method=args.method,
            rtol=args.rtol,
            atol=args.atol,
            max_step=args.max_step,
            sample_period=args.sample_period,
            u_max=args.u_max,
            quantum=args.quantum,
            noise=_noise(args),
            progress=True,
            requirement=requirement,
            **backend,
            **({} if signals is None else {"signals": signals}),
        )
    except InputError:
        raise  # already names the file
    except ValueError as exc:
        raise InputError(f"{scenario.source}: {exc}") from None
    if result.stats.get("note"):  # the automatic choice fell back to the reference path
        _note(result.stats["note"])
    if pick_worst:
        w = worst_subsystem(result)
        first = range(1, min(scenario.N, FIRST_SUBSYSTEMS) + 1)
        keep = sorted(set(first) | {w})
        result = keep_signals(result, [f"x{i}_1" for i in keep] + [f"u{i}" for i in keep])
    out.mkdir(parents=True, exist_ok=True)
    values = result.t.size * (len(result.names) + 1)
    fmt = args.format
    if fmt == "auto":
        fmt = "parquet" if values > CSV_VALUES else "csv"
        if fmt == "parquet":
            _note(f"trajectory of {values:,} values: writing Parquet (trajectory.parquet), not CSV")
    stale = out / ("trajectory.csv" if fmt == "parquet" else "trajectory.parquet")
    if stale.is_file():
        stale.unlink()
        _note(f"removed {stale} of an earlier run")
    if fmt == "parquet":
        write_parquet(result, out / "trajectory.parquet")
    else:
        result.to_csv(out / "trajectory.csv")
    write_summary(result, out / "summary.json")
    complete = all(f"x{i}_1" in result and f"u{i}" in result for i in range(1, result.N + 1))
    if not args.no_plots:
        if complete and result.N <= TABLE_ROWS:
            from ..plots import plot_run

            plot_run(result, out)
        else:
            _note(
                "figures skipped: they need every subsystem's signals (at most "
                f"{TABLE_ROWS} subsystems); use --no-plots"
            )
    print_summary(result)
    s = result.stats
    print(
        f"{s['method']} rtol={s['rtol']:g} atol={s['atol']:g}: {s['steps']} steps, "
        f"{s['nfev']} RHS calls, {s['wall_s']:.2f} s; wrote {out}/"
    )
    if "realloop" in result.info:
        print(f"real loop: {result.info['realloop']}")
    verdict = result.info.get("requirement")
    if verdict is not None:
        word = "met" if verdict["satisfied"] else "VIOLATED"
        rho = verdict["robustness"]
        print(f"requirement {word}: robustness {rho:+.6g} of {verdict['formula']}")
    result.raise_for_status()
    if verdict is not None and not verdict["satisfied"]:
        return EXIT_VIOLATION
    return 0


def _requirement(args: argparse.Namespace, scenario):
    """The parsed ``--requirement`` with its signals checked against the closed loop."""
    from ..requirements import loop_signal_names, parse_requirement

    if args.requirement is None:
        return None
    try:
        req = parse_requirement(args.requirement)
    except InputError as exc:
        raise InputError(f"--requirement: {str(exc).removeprefix('requirement: ')}") from None
    kinds = [args.controller or s.controller.kind for s in scenario.subsystems]
    return req.check_for(loop_signal_names(scenario.orders, kinds), "--requirement")


def write_summary(result, path: Path) -> Path:
    """``summary.json``: :meth:`SimulationResult.summary_dict`, and the requirement's verdict
    (``{"formula", "robustness", "satisfied"}``) at the top level when one was given."""
    import json

    from .._atomic import write_text
    from ..sim.result import _jsonable

    data = result.summary_dict()
    if "requirement" in result.info:
        data["requirement"] = result.info["requirement"]
    write_text(path, json.dumps(_jsonable(data), indent=2) + "\n")
    return path
