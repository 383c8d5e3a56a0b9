"""Compile the engine's entry points ahead of use, each once, on several cores.

The compiled engine is one module for every plant (:mod:`resilient_dsc.sim._fast.modules`);
each entry point compiles on its first call on a machine and is cached on disk.
:func:`warm_engine` makes those first calls on a tiny run each, spread over processes, so a
test run, a cluster image or a new laptop pays the compile once, in parallel, before the real
work. Already cached entry points load in about a second.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool


def _explicit() -> None:
    """RK45: one run and a run in pieces (a batch runs the same entry points)."""
    from .front import simulate

    simulate("example2", backend="compiled", method="RK45", horizon=0.05)
    simulate("example2", backend="compiled", method="RK45", horizon=0.05, progress=lambda *a: 0)


def _sampled() -> None:
    from .front import simulate

    simulate("example2", backend="compiled", method="RK45", horizon=0.05, sample_period=0.01)


def _stiff() -> None:
    """ROS34PW2: one run and a run in pieces."""
    from .front import simulate

    simulate("example2", backend="compiled", method="ROS34PW2", horizon=0.05)
    simulate("example2", backend="compiled", method="ROS34PW2", horizon=0.05, progress=lambda *a: 0)


def _multistep() -> None:
    """LSODA: one run and a run in pieces."""
    from .front import simulate

    simulate("example2", backend="compiled", method="LSODA", horizon=0.05)
    simulate("example2", backend="compiled", method="LSODA", horizon=0.05, progress=lambda *a: 0)


def _parallel() -> None:
    """The parallel twins (loops of at least ``PARALLEL_MIN_STATES`` states)."""
    from .front import simulate

    simulate("ring:1000", backend="compiled", method="RK45", horizon=0.01, rtol=1e-3)


#: name -> job that compiles a group of entry points (largest first)
WARM_JOBS: dict[str, Callable[[], None]] = {
    "explicit": _explicit,
    "stiff": _stiff,
    "multistep": _multistep,
    "sampled": _sampled,
    "parallel": _parallel,
}
#: the jobs :func:`warm_engine` runs by default: all but the parallel twins, which only loops
#: of at least ``PARALLEL_MIN_STATES`` states run (``warm_engine(["parallel"])`` compiles them).
#: In the order that balances two processes: the two largest first (each process also compiles
#: the functions every job shares), then ROS34PW2 after the explicit pairs and the sampled loop
#: (which calls the explicit step loop, by then on disk) after LSODA
DEFAULT_JOBS = ("explicit", "multistep", "stiff", "sampled")
#: every job, the parallel twins third: the two largest first, then the twins on whichever
#: process frees up first (``resilient-dsc warm --all``, the test suite's set-up)
ALL_JOBS = (*DEFAULT_JOBS[:2], "parallel", *DEFAULT_JOBS[2:])


def unknown_jobs(names) -> list[str]:
    """The names among ``names`` that are not jobs of :data:`WARM_JOBS`, in their order."""
    return [n for n in dict.fromkeys(names) if n not in WARM_JOBS]


def _timed(name: str) -> tuple[str, float]:
    t0 = time.perf_counter()
    WARM_JOBS[name]()
    return name, time.perf_counter() - t0


def warm_engine(
    jobs: list[str] | None = None,
    processes: int = 2,
    progress: Callable[[str], None] | None = None,
) -> dict[str, float]:
    """Compile (or load) the engine's entry points: ``jobs`` (default: :data:`DEFAULT_JOBS`;
    the names of :data:`WARM_JOBS`) on ``processes`` processes; returns seconds per job.

    The processes are *spawned* (they import the caller's main module again), so a script
    calls it under ``if __name__ == "__main__":``::

        from resilient_dsc import warm_engine

        if __name__ == "__main__":
            warm_engine(["explicit", "parallel"])
    """
    names = list(DEFAULT_JOBS) if jobs is None else list(jobs)
    unknown = unknown_jobs(names)
    if unknown:
        raise ValueError(f"unknown warm-up job(s) {unknown}; known: {', '.join(WARM_JOBS)}")
    out: dict[str, float] = {}
    ctx = multiprocessing.get_context("spawn")  # no fork of a process with Numba threads
    try:
        with ProcessPoolExecutor(max_workers=max(1, processes), mp_context=ctx) as pool:
            futures = [pool.submit(_timed, n) for n in names]
            for f in as_completed(futures):
                name, seconds = f.result()
                out[name] = seconds
                if progress is not None:
                    progress(f"engine: {name} ready in {seconds:.1f} s")
    except BrokenProcessPool:
        done = ", ".join(out) or "none"
        raise RuntimeError(
            f"warm_engine: a warm-up process died (jobs done: {done}). Its processes are "
            "spawned and import the main module again: call warm_engine under "
            '`if __name__ == "__main__":` in a script; otherwise the process ran out of '
            "memory or was killed (its error is printed above)"
        ) from None
    return out


__all__ = ["ALL_JOBS", "DEFAULT_JOBS", "WARM_JOBS", "unknown_jobs", "warm_engine"]
