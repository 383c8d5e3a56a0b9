"""Running tasks on Dask: a LocalCluster by default, or an existing scheduler.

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
import gc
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


TASKS_PER_WORKER = 8  #: reference backend: tasks per worker (a run takes 0.1-20 s)
MAX_BATCH = 32  #: reference backend: at most this many units per task
BATCH_TASKS_PER_WORKER = 8  #: compiled backend: tasks per worker (one batch call per controller)
MIN_BATCH, MAX_BATCH_COMPILED = 32, 600  #: compiled backend: units per task


def default_batch_size(n_units: int, n_workers: int, backend: str = "reference") -> int:
    """Units per task.

    Reference backend: about 8 tasks per worker, at most 32 units. Compiled backend (a unit
    takes a few ms in the compiled batch, so the per-task overhead of Dask and of the part file
    matters): about 8 tasks per worker, 32 to 600 units each.
    """
    workers = max(1, n_workers)
    if backend == "compiled":
        size = math.ceil(n_units / (BATCH_TASKS_PER_WORKER * workers))
        return max(1, min(n_units, max(MIN_BATCH, min(MAX_BATCH_COMPILED, size))))
    return max(1, min(MAX_BATCH, math.ceil(n_units / (TASKS_PER_WORKER * workers))))


def batches(units: list[Unit], size: int) -> list[list[Unit]]:
    return [units[k : k + size] for k in range(0, len(units), size)]


LOOPBACK = "127.0.0.1"


@contextlib.contextmanager
def local_cluster(
    n_workers: int, *, dashboard: bool = False, security=None, on_dashboard=None
) -> Iterator:
    """A LocalCluster on loopback: ``n_workers`` processes, 1 thread each.

    Every socket of the cluster (scheduler, workers, nannies) listens on 127.0.0.1. The
    dashboard is off unless ``dashboard=True``; then it listens on 127.0.0.1 at an ephemeral
    port and ``on_dashboard(url)`` is called with its address. ``security``: a
    :class:`distributed.security.Security` for a TLS cluster (tests).
    """
    import dask
    from distributed import Client, LocalCluster

    kwargs = {}
    if security is not None:
        kwargs.update(security=security, protocol="tls://")
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host=LOOPBACK,
            dashboard_address=f"{LOOPBACK}:0" if dashboard else None,
            worker_dashboard_address=None,
            # the scheduler's HTTP server (health and metrics routes; the dashboard only when
            # asked) on loopback at an ephemeral port: never ":0" (every interface), never
            # the default 8787 (another cluster may hold it)
            scheduler_kwargs={"dashboard": dashboard, "dashboard_address": f"{LOOPBACK}:0"},
            silence_logs=logging.ERROR,
            **kwargs,
        )
    try:
        with Client(cluster, security=security) as client:
            if dashboard and on_dashboard is not None:
                on_dashboard(client.dashboard_link)
            yield client
    finally:
        cluster.close()


def tls_security(ca_file: str | None, cert: str | None, key: str | None):
    """The :class:`~distributed.security.Security` of ``--tls-ca-file/--tls-cert/--tls-key``.

    None when no flag is given (then Dask's own configuration applies: the
    ``distributed.comm.tls`` settings of its config files or ``DASK_DISTRIBUTED__COMM__TLS__*``
    environment variables). All three flags are needed together: the CA that signed the
    scheduler's certificate, and this client's certificate and key.
    """
    from ..errors import InputError

    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    if all(v is None for v in given.values()):
        return None
    missing = [k for k, v in given.items() if v is None]
    if missing:
        raise InputError(
            f"{missing[0]}: missing: a TLS client needs --tls-ca-file, --tls-cert and --tls-key "
            "(or none of them, to use Dask's distributed.comm.tls configuration)"
        )
    for flag, path in given.items():
        try:
            with open(path, "rb") as fh:
                head = fh.read(4096)
        except OSError as exc:
            raise InputError(f"{flag}: cannot read {path!r}: {exc.strerror or exc}") from None
        if b"-----BEGIN" not in head:
            raise InputError(f"{flag}: {path!r} is not a PEM file")
    from distributed.security import Security

    return Security(
        tls_ca_file=str(ca_file),
        tls_client_cert=str(cert),
        tls_client_key=str(key),
        require_encryption=True,
    )


@contextlib.contextmanager
def connect(address: str, *, security=None, timeout: str = "20s") -> Iterator:
    """A client of an existing ``dask.distributed`` scheduler at ``address``.

    ``security``: a :class:`distributed.security.Security` (:func:`tls_security`); None uses
    Dask's configuration (``distributed.comm.tls.*`` for a ``tls://`` address).
    """
    from distributed import Client

    from ..errors import InputError

    if security is not None and not address.startswith("tls://"):
        raise InputError(f"--scheduler: the TLS flags need a tls:// address, got {address!r}")
    try:
        client = Client(address, timeout=timeout, security=security)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        failure = f"{type(exc).__name__}: {exc}"
    else:
        failure = None
    if failure is not None:
        # the half-made client is garbage now (the exception's frames held it): finalise it
        # here, where no lock of Dask's loop runner is held. Left to a later collection, its
        # __del__ (which stops its loop runner) can run inside another client's start, which
        # holds that lock, and wait on it forever
        gc.collect()
        hint = ""
        if address.startswith("tls://"):
            hint = (
                " (a TLS scheduler needs the CA and this client's certificate: --tls-ca-file, "
                "--tls-cert, --tls-key or Dask's distributed.comm.tls configuration)"
            )
        raise InputError(
            f"--scheduler: cannot reach a dask scheduler at {address!r}: {failure}{hint}"
        )
    with client:
        yield client


def warm_up(client, task_fn: Callable, ref: ScenarioRef, settings: RunSettings, units) -> None:
    """Run ``units`` once on every worker with a tiny horizon (loads the compiled kernel).

    Each worker process loads the compiled module from Numba's disk cache on its first batch;
    doing it here keeps that one-off cost out of the measured sweep rate. ``client`` None:
    the same in this process.
    """
    from dataclasses import replace

    T = min(settings.output_step, settings.horizon)
    tiny = replace(settings, horizon=T, output_step=T)
    if client is None:
        task_fn(ref, tiny, units)
        return
    futures = [
        client.submit(task_fn, ref, tiny, units, workers=[w], pure=False, allow_other_workers=True)
        for w in client.nthreads()
    ]
    from distributed import wait

    wait(futures, timeout=600)


def open_client(
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    *,
    dashboard: bool = False,
    security=None,
    label: str = "sweep",
):
    """The client a many-run job uses (context manager), in this order of precedence.

    ``client`` as given (not closed here); else a client of ``scheduler`` (:func:`connect`,
    TLS through ``security``); else a loopback LocalCluster of ``workers`` processes
    (:func:`local_cluster`, the dashboard only with ``dashboard=True``, its URL on stderr);
    else (``workers`` None or 0) no Dask at all: the context yields None.
    """
    import sys

    if client is not None:
        return contextlib.nullcontext(client)
    if scheduler is not None:
        return connect(scheduler, security=security)
    if not workers:
        return contextlib.nullcontext(None)

    def show(url: str) -> None:
        print(f"{label}: Dask dashboard at {url}", file=sys.stderr)

    return local_cluster(int(workers), dashboard=dashboard, on_dashboard=show)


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

    ``client`` None: no Dask; the same tasks run one after the other in this process (each
    compiled batch over every core when ``settings.threads`` is None), nothing to quarantine.

    Tasks that come back as ``KilledWorker`` are quarantined: after the main pass their
    units run one task at a time, alone on the cluster, so a second worker death can be
    blamed on the one run in flight (recorded ``failed``), not on its neighbours.
    """
    if client is None:
        for batch in batches(units, batch_size):
            on_rows(task_fn(ref, settings, batch))
        return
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
                    columns=settings.columns,
                )
            ]
        except Exception as exc:
            if fut.status != "error" or isinstance(exc, FutureCancelledError):
                raise  # lost scheduler, cancelled: stop here; the sweep resumes later
            return [
                failed_row(
                    p, c, f"task failed twice: {type(exc).__name__}: {exc}", 0.0, settings.columns
                )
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
