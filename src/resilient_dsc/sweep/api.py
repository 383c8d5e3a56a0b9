"""``sweep(spec, out=..., client=None)``: plan, resume, run on Dask, store, plot (issue 5)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa

from ..errors import InputError
from . import store
from .execute import connect, default_batch_size, local_cluster, n_workers_of, run_units
from .plan import Plan, fingerprint, make_plan
from .progress import Progress
from .run import run_task
from .spec import SweepSpec, load_spec, spec_from_dict


def resolve_backend(choice: str, plan: Plan) -> tuple[str, str]:
    """``(backend, why)``: ``compiled`` if asked or (``auto``) if it imports and a probe runs."""
    if choice == "reference":
        return "reference", "asked for in the spec"
    try:
        import resilient_dsc.sim.compiled  # noqa: F401

        from ..sim.simulate import simulate
        from .run import run_scenario

        point, controller = plan.units[0]
        probe = run_scenario(plan.base, point, controller, plan.settings)
        T = min(0.2, plan.settings.horizon)
        simulate(probe, horizon=T, output_step=T, backend="compiled", **dict(plan.settings.solver))
    except Exception as exc:
        if choice == "compiled":
            raise InputError(
                f"{plan.spec.source}: backend: 'compiled' is not usable here: "
                f"{type(exc).__name__}: {exc}; use backend = 'reference' or 'auto'"
            ) from None
        return "reference", f"compiled backend unavailable ({type(exc).__name__}: {exc})"
    return "compiled", "compiled backend imported and a probe run worked"


def as_spec(spec: SweepSpec | Mapping | str | Path) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, Mapping):
        return spec_from_dict(spec)
    return load_spec(spec)


def prepare(spec: SweepSpec, out: Path) -> tuple[Plan, dict, pa.Table | None]:
    """Everything before a worker starts: plan, folder check, existing results, backend."""
    plan = make_plan(spec)
    if not plan.runs:
        raise InputError(f"{spec.source}: grid: the sweep has no runs")
    fp = fingerprint(plan)
    meta = store.read_meta(out)
    if meta is not None and meta.get("fingerprint") != fp:
        raise InputError(
            f"{out / store.META}: fingerprint: the results in {out} come from a different "
            f"sweep (scenario, settings or axes differ: {meta.get('fingerprint')} != {fp}); "
            "use another --out folder or delete this one"
        )
    if meta is not None:  # resume with what the earlier sessions used
        # the backend of the first session, so every row of a folder comes from one backend
        backend, why = meta["backend"], meta.get("backend_reason", "")
        if backend == "compiled":  # refuse now rather than record every run 'failed'
            resolve_backend("compiled", plan)
        L = meta.get("domination_L")
    else:
        backend, why = resolve_backend(spec.backend, plan)
        L = plan.settings.domination_L
    plan = replace(plan, settings=replace(plan.settings, backend=backend, domination_L=L))
    meta = dict(meta or {})
    meta.update(
        fingerprint=fp,
        spec=spec.source,
        name=spec.name,
        scenario=spec.scenario,
        controllers=list(spec.controllers),
        backend=backend,
        backend_reason=why,
        domination_L=L,
        horizon=plan.settings.horizon,
        output_step=plan.settings.output_step,
        stable_bound=spec.stable_bound,
        solver=dict(spec.solver),
        axis_columns=list(plan.axis_columns),
        n_runs=len(plan.runs),
        n_rows=plan.n_units,
    )
    existing = store.read_results(out, store.results_schema(plan.axis_columns))
    return plan, meta, existing


def sweep(
    spec: SweepSpec | Mapping | str | Path,
    *,
    out: str | Path,
    client=None,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    plots: bool = True,
    task_fn: Callable = run_task,
) -> pa.Table:
    """Run (or resume) a sweep and return its results table.

    Parameters
    ----------
    spec : SweepSpec, mapping or path
        A validated spec, a parsed TOML table, or a ``.toml`` file.
    out : path
        Output folder: ``results.parquet/`` (part files), ``sweep.json``, figures.
    client : distributed.Client, optional
        Use this client. Else ``scheduler`` (``tcp://host:port``) is connected to, else a
        LocalCluster of ``workers`` processes (1 thread each) is started for this call.
    progress, plots : bool
        Progress bar on stderr; ``map_<controller>.png`` and ``boundary.png`` in ``out``.
    task_fn : callable
        The task function (default :func:`~.run.run_task`), replaceable for tests.

    Returns
    -------
    pyarrow.Table
        One row per (run, controller) of this spec, in spec order (``.to_pandas()`` for a
        DataFrame). Columns: ``run_id``, ``controller``, ``sample``, axis values, ``status``,
        ``message``, ``ultimate_bound``, ``settling_time``, ``max_abs_u``, ``iae_x1``,
        ``final_Pihat_max``, ``wall_s``.
    """
    spec = as_spec(spec)
    out = Path(out)
    plan, meta, existing = prepare(spec, out)
    done = store.done_keys(existing)
    todo = [(p, c) for p, c in plan.units if (p.run_id, c) not in done]
    already = plan.n_units - len(todo)
    schema = store.results_schema(plan.axis_columns)
    if todo:
        out.mkdir(parents=True, exist_ok=True)
        sessions = meta.setdefault("sessions", [])
        session = {"started": _now(), "todo_rows": len(todo), "already_done": already}
        sessions.append(session)
        store.write_meta(out, meta)
        writer = store.PartWriter(out, schema, {"sweep": spec.name, "backend": meta["backend"]})
        bar = Progress(plan.n_units, already, enabled=progress)

        def on_rows(rows):
            writer.write(rows)
            bar.update(len(rows), sum(r["status"] == "failed" for r in rows))

        with _client(client, scheduler, workers) as c:
            n_workers = max(1, n_workers_of(c))
            size = spec.batch_size or default_batch_size(len(todo), n_workers)
            t0 = time.perf_counter()
            bar.start()
            try:
                run_units(c, plan.ref, plan.settings, todo, size, on_rows, task_fn)
            finally:
                bar.close()
        wall = time.perf_counter() - t0
        session.update(
            finished=_now(),
            wall_s=wall,
            workers=n_workers,
            batch_size=size,
            rows_per_s=len(todo) / wall if wall > 0 else None,
            runs_per_s=len(todo) / len(spec.controllers) / wall if wall > 0 else None,
        )
        store.write_meta(out, meta)
    elif progress:
        print(f"sweep: all {plan.n_units} simulations already done in {out}", file=sys.stderr)
    table = ordered(store.read_results(out, schema), plan)
    if plots:
        from .figures import write_figures

        write_figures(table, plan, out)
    return table


def ordered(table: pa.Table | None, plan: Plan) -> pa.Table:
    """The rows of this plan's (run, controller) pairs, in plan order."""
    schema = store.results_schema(plan.axis_columns)
    if table is None:
        return schema.empty_table()
    where = {
        k: i
        for i, k in enumerate(
            zip(table["run_id"].to_pylist(), table["controller"].to_pylist(), strict=True)
        )
    }
    idx = [where[(p.run_id, c)] for p, c in plan.units if (p.run_id, c) in where]
    return table.take(pa.array(idx, pa.int64())).replace_schema_metadata(None)


def _client(client, scheduler, workers):
    import contextlib

    if client is not None:
        return contextlib.nullcontext(client)
    if scheduler is not None:
        return connect(scheduler)
    return local_cluster(workers)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
