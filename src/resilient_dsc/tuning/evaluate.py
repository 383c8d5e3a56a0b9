"""Running jobs (one gain set x a list of profiles) on the compiled batch.

A *job* is ``(gains, variations)``: per-subsystem gain dicts and the profiles to run them on.
Without a Dask client every job of a call goes into **one** :func:`simulate_batch` call over
all cores; with a client each job is one task (``simulate_batch(..., workers=1)``: one Numba
thread per single-threaded worker), gathered in submission order. Either way the rows come
back in job order and are the same numbers (each run is integrated on its own).

With a :class:`~resilient_dsc.requirements.Requirement` in the setup every row also carries
the run's ``robustness`` and its ``status`` is the requirement's verdict: ``stable`` iff the run
finished with robustness >= 0 (``unstable``: finished, robustness < 0); the runs go through
:func:`~resilient_dsc.requirements.robustness_batch` (metrics only when the formula is made of
the compiled batch's fragments, trajectories otherwise). Without one, nothing changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..errors import InputError
from ..requirements import Requirement
from ..sweeps.plan import scenario_ref
from ..sweeps.run import ScenarioRef, load_base
from .objective import run_metrics

Job = tuple[list[dict], list[dict]]  #: (gains per subsystem, variations)


@dataclass(frozen=True)
class RunSetup:
    """What every job of a phase shares: scenario text, controller, horizon, solver."""

    ref: ScenarioRef
    controller: str
    horizon: float
    stable_bound: float
    solver: tuple[tuple[str, object], ...]  #: simulate_batch keyword arguments
    requirement: Requirement | None = None  #: the verdict of every run (None: stable_bound)


def make_setup(
    label: str,
    controller: str,
    horizon: float,
    stable_bound: float | None,
    solver: dict,
    requirement: Requirement | None = None,
):
    """The setup; ``stable_bound`` None (a requirement only): no ultimate-bound label. A
    requirement's signals are checked against the scenario's closed loop here (InputError),
    before any run."""
    ref = scenario_ref(label)
    if requirement is not None:
        check_requirement(requirement, load_base(ref), controller)
    return RunSetup(
        ref,
        controller,
        float(horizon),
        math.inf if stable_bound is None else float(stable_bound),
        tuple(sorted(solver.items())),
        requirement,
    )


def check_requirement(requirement: Requirement, scenario, controller: str | None) -> None:
    """InputError naming a signal of the formula that this closed loop does not have."""
    from ..requirements import loop_signal_names

    kinds = [controller or s.controller.kind for s in scenario.subsystems]
    requirement.check_signals(loop_signal_names(scenario.orders, kinds), "requirement")


def with_requirement(setup: RunSetup, requirement: Requirement | None, source: str) -> RunSetup:
    """``setup`` judging every run by ``requirement`` (checked against the closed loop; an
    unknown signal is an InputError naming ``source``); None: ``setup`` as it is."""
    from dataclasses import replace

    if requirement is None:
        return setup
    try:
        check_requirement(requirement, load_base(setup.ref), setup.controller)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    return replace(setup, requirement=requirement)


def _rows(setup: RunSetup, runs: list[dict]) -> list[dict]:
    out = []
    for r in runs:
        row = run_metrics(r, setup.horizon, setup.stable_bound)
        if setup.requirement is not None:
            rho = float(r["robustness"])
            row["robustness"] = rho
            if row["status"] in ("stable", "unstable"):
                row["status"] = "stable" if rho >= 0 else "unstable"
        row["nfev"] = r["stats"]["nfev"]
        row["message"] = "" if r["status"] == "ok" else r["message"]
        out.append(row)
    return out


def _variations(job: Job) -> list[dict]:
    gains, variations = job
    return [{**v, "gains": gains} for v in variations]


def run_jobs_local(setup: RunSetup, jobs: Sequence[Job], workers: int | None = None):
    """Every job's rows, all runs in one compiled batch (``workers`` threads)."""
    from ..requirements import robustness_batch
    from ..sim.batch import simulate_batch

    flat = [v for job in jobs for v in _variations(job)]
    common = dict(controller=setup.controller, horizon=setup.horizon, workers=workers)
    base = load_base(setup.ref)
    if setup.requirement is None:
        runs = simulate_batch(base, flat, **common, **dict(setup.solver))
    else:
        runs = robustness_batch(base, flat, setup.requirement, **common, **dict(setup.solver))
    rows = _rows(setup, runs)
    out, k = [], 0
    for job in jobs:
        out.append(rows[k : k + len(job[1])])
        k += len(job[1])
    return out


def job_task(setup: RunSetup, job: Job) -> list[dict]:
    """One Dask task: one job on one thread."""
    return run_jobs_local(setup, [job], workers=1)[0]


def run_jobs(
    setup: RunSetup,
    jobs: Sequence[Job],
    client=None,
    on_done: Callable[[int], None] | None = None,
) -> list[list[dict]]:
    """Rows of every job, in job order (``on_done(j)`` as job ``j`` finishes).

    A job that raises comes back as the string of its error (the trial is then failed).
    """
    if client is None:
        try:
            out: list = run_jobs_local(setup, jobs)
        except (ValueError, RuntimeError, ArithmeticError):  # find the job that raises
            out = []
            for job in jobs:
                try:
                    out.append(run_jobs_local(setup, [job])[0])
                except (ValueError, RuntimeError, ArithmeticError) as exc:
                    out.append(f"{type(exc).__name__}: {exc}")
        if on_done is not None:
            for j in range(len(jobs)):
                on_done(j)
        return out
    from distributed import as_completed

    futures = [client.submit(job_task, setup, job, pure=False, retries=1) for job in jobs]
    index = {f.key: j for j, f in enumerate(futures)}
    results: list = [None] * len(jobs)
    try:
        for f in as_completed(futures):
            j = index[f.key]
            try:
                results[j] = f.result()
            except Exception as exc:  # a task error or a worker that died twice
                results[j] = f"{type(exc).__name__}: {exc}"
            if on_done is not None:
                on_done(j)
        return results
    finally:
        client.cancel([f for f in futures if not f.done()])
