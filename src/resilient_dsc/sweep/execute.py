"""Running tasks on Dask: a LocalCluster by default, or an existing scheduler (issue 5).

Failure handling:

* a run that raises is a ``failed`` row (caught in :func:`~.run.run_one`);
* a task that raises anyway is retried once by Dask (``retries=1``), then its rows are
  ``failed`` with the exception's message;
* a worker that dies mid-task: the scheduler reruns the task elsewhere. Our LocalCluster
  sets ``distributed.scheduler.allowed-failures = 1``, so a task in flight when a worker dies
  *twice* comes back as ``KilledWorker``; its runs are quarantined and, after the main pass,
  rerun one task at a time, alone on the cluster; a run whose worker dies twice while it
  runs alone is recorded ``failed``, never retried forever. (An external scheduler applies
  its own ``allowed-failures``, default 3.)
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
import uuid
from collections.abc import Callable, Iterator

from .run import RunPoint, RunSettings, ScenarioRef, failed_row, run_task

Unit = tuple[RunPoint, str]
ALLOWED_FAILURES = 1  #: worker deaths a task survives on our LocalCluster (2nd: KilledWorker)
WATCH_S = 5.0  #: seconds between checks that the cluster still has workers
NO_WORKER_S = 120.0  #: give up (resumably) after this long without any worker


def default_batch_size(n_units: int, n_workers: int) -> int:
    """Units per task: about 8 tasks per worker, at most 32 units, at least 1."""
    return max(1, min(32, math.ceil(n_units / max(1, 8 * n_workers))))


def batches(units: list[Unit], size: int) -> list[list[Unit]]:
    return [units[k : k + size] for k in range(0, len(units), size)]


@contextlib.contextmanager
def local_cluster(n_workers: int) -> Iterator:
    """A LocalCluster on loopback: ``n_workers`` processes, 1 thread each."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=":0",  # an ephemeral port: never collides with 8787
            silence_logs=logging.ERROR,
        )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


@contextlib.contextmanager
def connect(address: str) -> Iterator:
    """A client of an existing ``dask.distributed`` scheduler at ``address``."""
    from distributed import Client

    from ..errors import InputError

    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"--scheduler: cannot reach a dask scheduler at {address!r}: {exc}"
        ) from None
    with client:
        yield client


def n_workers_of(client, default: int = 1) -> int:
    """Workers known to the scheduler (``default`` if it cannot be asked)."""
    try:
        return len(client.nthreads())
    except Exception:  # pragma: no cover - scheduler without info
        return default


def run_units(
    client,
    ref: ScenarioRef,
    settings: RunSettings,
    units: list[Unit],
    batch_size: int,
    on_rows: Callable[[list[dict]], None],
    task_fn: Callable = run_task,
) -> None:
    """Submit ``units`` in batches; hand each finished task's rows to ``on_rows``.

    Tasks that come back as ``KilledWorker`` are quarantined: after the main pass their
    units run one task at a time, alone on the cluster, so a second worker death can be
    blamed on the one run in flight (recorded ``failed``), not on its neighbours.
    """
    from distributed import KilledWorker
    from distributed.client import FutureCancelledError

    token = uuid.uuid4().hex[:8]
    counter = iter(range(10**12))

    def submit(batch: list[Unit]):
        key = f"sweep-{token}-{next(counter)}"
        return client.submit(task_fn, ref, settings, batch, key=key, retries=1, pure=False)

    def outcome(fut, batch: list[Unit], alone: bool) -> list[dict] | None:
        try:
            return fut.result()
        except KilledWorker:
            if not alone:
                return None  # quarantine
            p, c = batch[0]
            return [
                failed_row(
                    p,
                    c,
                    "KilledWorker: the worker died twice while running this run alone; not retried",
                )
            ]
        except Exception as exc:
            if fut.status != "error" or isinstance(exc, FutureCancelledError):
                raise  # lost scheduler, cancelled: stop here; the sweep resumes later
            return [
                failed_row(p, c, f"task failed twice: {type(exc).__name__}: {exc}")
                for p, c in batch
            ]

    futures = {submit(b): b for b in batches(units, batch_size)}
    quarantine: list[Unit] = []
    pending = set(futures)
    while pending:
        done, pending = finished(client, pending)
        for fut in done:
            batch = futures.pop(fut)
            rows = outcome(fut, batch, alone=False)
            if rows is None:
                quarantine.extend(batch)
            else:
                on_rows(rows)
    for unit in quarantine:
        fut = submit([unit])
        finished(client, {fut})
        on_rows(outcome(fut, [unit], alone=True))


def finished(client, pending: set) -> tuple[set, set]:
    """Wait until some of ``pending`` finish: ``(done, still pending)``.

    Raises :class:`~resilient_dsc.errors.SimulationError` when the cluster has had no
    worker for :data:`NO_WORKER_S` seconds (every finished task is already on disk).
    """
    from distributed import wait

    from ..errors import SimulationError

    since = None
    while True:
        try:
            done, rest = wait(list(pending), timeout=WATCH_S, return_when="FIRST_COMPLETED")
            return set(done), set(rest)
        except TimeoutError:
            if n_workers_of(client, default=0) > 0:
                since = None
            elif since is None:
                since = time.monotonic()
            elif time.monotonic() - since > NO_WORKER_S:
                raise SimulationError(
                    f"the Dask cluster has had no worker for {NO_WORKER_S:.0f} s; the results "
                    "finished so far are saved: rerun the same command to resume"
                ) from None
