"""``resilient-dsc warm``: compile the engine ahead of use, spread over processes.

A new machine, a CI job, a cluster image or a Dask worker host pays the engine's compile once
(about a minute on two cores); this command pays it up front, on several processes, and says
where the result is cached (:func:`~resilient_dsc.sim.engine_cache_dir`; keep that folder, or
set ``RESILIENT_DSC_CACHE`` to a shared one, and no later process compiles).
"""

from __future__ import annotations

import argparse
import sys
import time

from ..errors import InputError
from ..sim import engine_cache_dir
from ..warm import ALL_JOBS, DEFAULT_JOBS, WARM_JOBS, unknown_jobs, warm_engine
from ._args import positive_int

NAME = "warm"
HELP = "compile the engine ahead of use on several processes (cached on disk)"
ORDER = 85


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--jobs",
        metavar="JOB[,JOB...]",
        help=f"warm-up jobs to run (default: {','.join(DEFAULT_JOBS)}; known: "
        f"{', '.join(WARM_JOBS)}; 'parallel' is the twins of loops of 3,000 states and more)",
    )
    p.add_argument(
        "--all", action="store_true", help="every job, the parallel twins of large loops included"
    )
    p.add_argument(
        "--processes", type=positive_int, default=2, help="processes to spread the jobs over (2)"
    )


def _jobs(args: argparse.Namespace) -> list[str]:
    if args.all and args.jobs is not None:
        raise InputError("--jobs and --all: give one of them")
    if args.all:
        return list(ALL_JOBS)
    if args.jobs is None:
        return list(DEFAULT_JOBS)
    names = [j.strip() for j in args.jobs.split(",") if j.strip()]
    if not names:
        raise InputError(f"--jobs: give at least one job, e.g. --jobs {DEFAULT_JOBS[0]}")
    unknown = unknown_jobs(names)
    if unknown:
        raise InputError(
            f"--jobs: unknown job(s) {', '.join(unknown)}; known: {', '.join(WARM_JOBS)}"
        )
    return list(dict.fromkeys(names))


def main(args: argparse.Namespace) -> int:
    jobs = _jobs(args)
    print(
        f"warm: {len(jobs)} job(s) ({', '.join(jobs)}) on {args.processes} process(es)",
        file=sys.stderr,
        flush=True,
    )
    t0 = time.perf_counter()
    warm_engine(
        jobs, processes=args.processes, progress=lambda m: print(m, file=sys.stderr, flush=True)
    )
    seconds = time.perf_counter() - t0
    print(f"warm: compiled or loaded in {seconds:.1f} s; cached in {engine_cache_dir()}")
    return 0
