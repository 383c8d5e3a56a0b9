"""``sweep(spec, out=..., client=None)``: plan, resume or retry, run on Dask, store, plot."""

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
from .execute import (
    default_batch_size,
    n_workers_of,
    open_client,
    run_units,
    warm_up,
)
from .plan import Plan, fingerprint, identity, make_plan, run_settings_of
from .progress import Progress
from .run import choose_methods, run_task
from .spec import SweepSpec, load_spec, spec_from_dict


def resolve_backend(choice: str, plan: Plan) -> tuple[str, str]:
    """``(backend, why)``: ``compiled`` if asked or (``auto``) if it imports and a probe runs."""
    if choice == "reference":
        return "reference", "asked for in the spec"
    try:
        import resilient_dsc.sim.compiled  # noqa: F401

        from ..front import simulate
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


def prepare(
    spec: SweepSpec, out: Path, retry_failed: bool = False
) -> tuple[Plan, dict, pa.Table | None, dict]:
    """Everything before a worker starts: plan, folder check, existing results, backend.

    Returns ``(plan, meta, existing rows, changed)``; ``changed`` maps each integrator
    setting (:data:`~.plan.RETRY_SETTINGS`) that differs from the folder's to ``[old, new]``:
    allowed only with ``retry_failed`` (the failed rows are rerun with the new settings).
    """
    plan = make_plan(spec)
    if not plan.runs:
        raise InputError(f"{spec.source}: grid: the sweep has no runs")
    fp, ident, settings_now = fingerprint(plan), identity(plan), run_settings_of(plan)
    meta = store.read_meta(out)
    changed: dict = {}
    if meta is not None and meta.get("fingerprint") != fp:
        same_rows = meta.get("identity") == ident
        if same_rows:
            old = meta.get("run_settings") or {}
            changed = {k: [old.get(k), v] for k, v in settings_now.items() if old.get(k) != v}
        if not (same_rows and retry_failed):
            hint = "use another --out folder or delete this one"
            if same_rows:
                what = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
                hint = (
                    f"only the integrator settings differ ({what}): add --retry-failed to "
                    f"rerun the failed rows with them, or {hint}"
                )
            raise InputError(
                f"{out / store.META}: fingerprint: the results in {out} come from a different "
                f"sweep (scenario, settings or axes differ: {meta.get('fingerprint')} != {fp}); "
                + hint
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
        identity=ident,
        run_settings=settings_now,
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
        **({} if spec.requirement is None else {"requirement": plan.settings.requirement.text}),
        solver=dict(spec.solver),
        axis_columns=list(plan.axis_columns),
        n_runs=len(plan.runs),
        n_rows=plan.n_units,
    )
    schema = store.results_schema(plan.axis_columns, plan.settings.columns)
    existing = store.read_results(out, schema)
    return plan, meta, existing, changed


def failed_keys(table: pa.Table | None) -> set[tuple[str, str]]:
    """(run_id, controller) of the ``failed`` rows of ``table``."""
    if table is None:
        return set()
    return {
        (r, c)
        for r, c, s in zip(
            table["run_id"].to_pylist(),
            table["controller"].to_pylist(),
            table["status"].to_pylist(),
            strict=True,
        )
        if s == "failed"
    }


def sweep(
    spec: SweepSpec | Mapping | str | Path,
    *,
    out: str | Path,
    client=None,
    scheduler: str | None = None,
    workers: int | None = 2,
    progress: bool = True,
    plots: bool = True,
    task_fn: Callable = run_task,
    retry_failed: bool = False,
    dashboard: bool = False,
    security=None,
) -> pa.Table:
    """Run (or resume) a sweep and return its results table.

    Parameters
    ----------
    spec : SweepSpec, mapping or path
        A validated spec, a parsed TOML table, or a ``.toml`` file.
    out : path
        Output folder: ``results.parquet/`` (part files), ``sweep.json``, figures.
    client : distributed.Client, optional
        Use this client. Else ``scheduler`` (``tcp://host:port`` or ``tls://host:port``) is
        connected to, else a LocalCluster of ``workers`` processes (1 thread each, every
        socket on 127.0.0.1) is started for this call; ``workers=None``: no Dask, the same
        tasks run one after the other in this process, each compiled batch over every core
        (no cluster to start, to warm up or to stop; no isolation from a crashing run).
    progress, plots : bool
        Progress on stderr; ``map_<controller>.png`` and ``boundary.png`` in ``out``.
    task_fn : callable
        The task function (default :func:`~.run.run_task`), replaceable for tests.
    retry_failed : bool
        Rerun exactly the ``failed`` rows of ``out`` (nothing else); their new rows replace
        them atomically. Only then may the integrator settings (``method``, ``rtol``,
        ``atol``, ``max_step``, ``max_nfev``) differ from the folder's; ``sweep.json``
        records the change in the session.
    dashboard : bool
        Start the LocalCluster's dashboard (127.0.0.1, ephemeral port; URL on stderr).
    security : distributed.security.Security, optional
        TLS settings for ``scheduler`` (default: Dask's configuration).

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
    plan, meta, existing, changed = prepare(spec, out, retry_failed)
    done = store.done_keys(existing)
    schema = store.results_schema(plan.axis_columns, plan.settings.columns)
    if retry_failed:
        bad = failed_keys(existing)
        todo = [(p, c) for p, c in plan.units if (p.run_id, c) in bad]
        missing = sum((p.run_id, c) not in done for p, c in plan.units)
        already = plan.n_units - len(todo) - missing
        if missing and progress:
            print(
                f"sweep: {missing} simulations of this spec are not in {out} yet; "
                "--retry-failed reruns only the failed ones (rerun without it to add them)",
                file=sys.stderr,
            )
    else:
        todo = [(p, c) for p, c in plan.units if (p.run_id, c) not in done]
        already = plan.n_units - len(todo)
    if todo and plan.settings.backend == "compiled" and "method" not in dict(spec.solver):
        # one integrator per controller for the whole sweep (kept across its sessions)
        chosen = meta.get("methods") or choose_methods(
            plan.base, list(plan.runs), list(spec.controllers), plan.settings
        )
        meta["methods"] = chosen
        methods = tuple((c, v["method"]) for c, v in chosen.items())
        plan = replace(plan, settings=replace(plan.settings, methods=methods))
    if todo or changed:
        out.mkdir(parents=True, exist_ok=True)
        sessions = meta.setdefault("sessions", [])
        session = {"started": _now(), "todo_rows": len(todo), "already_done": already}
        generation = 0
        if retry_failed:
            generation = store.max_generation(out) + 1
            session.update(retry_failed=True, generation=generation)
            if changed:
                session["run_settings_changed"] = changed
        sessions.append(session)
        store.write_meta(out, meta)
    if todo:
        writer = store.PartWriter(
            out, schema, {"sweep": spec.name, "backend": meta["backend"]}, generation
        )
        bar = Progress(already + len(todo), already, enabled=progress)

        def on_rows(rows):
            writer.write(rows)
            bar.update(len(rows), sum(r["status"] == "failed" for r in rows))

        with open_client(client, scheduler, workers, dashboard=dashboard, security=security) as c:
            settings = plan.settings
            here = c is None
            if here:  # in process: each batch call on every core
                settings = replace(settings, threads=None)
            n_workers = max(1, _threads() if here else n_workers_of(c))
            backend = settings.backend
            # the same tasks as on n_workers Dask workers (so the same batch calls and rows)
            size = spec.batch_size or default_batch_size(len(todo), n_workers, backend)
            warm = 0.0
            if backend == "compiled":
                t_warm = time.perf_counter()
                units = list({c_: (p, c_) for p, c_ in todo}.values())  # one per controller
                try:
                    warm_up(c, task_fn, plan.ref, settings, units)
                except Exception:  # a warm-up is an optimisation; the sweep reports failures
                    pass
                warm = time.perf_counter() - t_warm
            t0 = time.perf_counter()
            bar.start()
            # compiled: tasks of a spread of the grid (fixed shuffle) cost about the same, so
            # the last tasks of the workers end together; rows are keyed, order is free
            work = spread(todo) if backend == "compiled" else todo
            try:
                run_units(c, plan.ref, settings, work, size, on_rows, task_fn)
            finally:
                bar.close()
            wall = time.perf_counter() - t0  # the runs, not the cluster's shutdown
        if retry_failed:
            session["replaced_rows"] = store.drop_superseded(out, schema)
        session.update(
            finished=_now(),
            wall_s=wall,
            warmup_s=warm,
            workers=n_workers,
            in_process=here,
            batch_size=size,
            rows_per_s=len(todo) / wall if wall > 0 else None,
            runs_per_s=len(todo) / len(spec.controllers) / wall if wall > 0 else None,
        )
        store.write_meta(out, meta)
    elif progress:
        if retry_failed:
            print(f"sweep: no failed simulations to retry in {out}", file=sys.stderr)
        else:
            print(f"sweep: all {plan.n_units} simulations already done in {out}", file=sys.stderr)
    table = ordered(store.read_results(out, schema), plan)
    if plots:
        from .figures import write_figures

        write_figures(table, plan, out)
    return table


def ordered(table: pa.Table | None, plan: Plan) -> pa.Table:
    """The rows of this plan's (run, controller) pairs, in plan order."""
    schema = store.results_schema(plan.axis_columns, plan.settings.columns)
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


def _threads() -> int:
    """Cores an in-process sweep's batch calls use (Numba's threads; 1 without Numba)."""
    try:
        import numba
    except ImportError:
        return 1
    return int(numba.get_num_threads())


def spread(units: list) -> list:
    """``units`` in a fixed pseudo-random order (seed 0): same input, same order."""
    import random

    out = list(units)
    random.Random(0).shuffle(out)
    return out


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
