"""From a batch of runs to a trial's objective value(s), constraints and summary.

Per run, every metric is the **max over subsystems** of the per-subsystem metric of
:meth:`SimulationResult.summary` (``settling_time``: the horizon when x_{i,1} never settles).
A run is *stable* when it reached the horizon with ultimate bound < ``stable_bound``.
Over the training set a metric is reduced by the spec's risk measure: ``worst`` (max),
``mean``, or ``cvar:alpha`` (mean of the worst ``1 - alpha`` fraction, at least one run).

Constraints (Optuna convention, feasible when <= 0):

* stability: ``n_not_stable`` when some run is not stable, else
  ``log10(worst ultimate bound / stable_bound)`` (negative);
* effort (optional ``max_abs_u``): ``log10(worst peak |u| / max_abs_u)``.

With an STL formula (``[constraints] stl``) a row carries the run's ``robustness`` rho and
its status is the formula's verdict (``stable`` iff finished with rho >= 0, see
:mod:`resilient_dsc.tuning.evaluate`); the constraints are then one value, ``n_unfinished``
when some run did not finish, else ``-min rho`` over the training runs: feasible iff the
robustness is >= 0 on every training profile (``max_abs_u``, if given, is in the formula).

Runs that did not finish (diverged, non-finite, integrator failure, max_nfev) have no
metric; objectives use :data:`PENALTY` for them, which only matters for infeasible trials.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .spec import METRICS, TuneSpec

PENALTY = 1e6  #: metric value of a run that did not finish
STATUSES = ("stable", "unstable", "diverged", "failed")


def run_metrics(run: dict, horizon: float, stable_bound: float) -> dict[str, float | str]:
    """``status`` (stable | unstable | diverged | failed) and each metric of one batch run."""
    subs = run["subsystems"]
    ok = run["status"] == "ok"

    def worst(key: str, missing: float) -> float:
        vals = [missing if s[key] is None else float(s[key]) for s in subs]
        v = max(vals)
        return v if math.isfinite(v) else math.inf

    out: dict[str, float | str] = {
        "ultimate_bound": worst("ultimate_bound", math.inf) if ok else math.inf,
        "max_abs_u": worst("max_abs_u", math.inf) if ok else math.inf,
        "iae_x1": worst("iae_x1", math.inf) if ok else math.inf,
        "settling_time": worst("settling_time", horizon) if ok else math.inf,
    }
    if ok:
        status = "stable" if out["ultimate_bound"] < stable_bound else "unstable"
    elif run["status"] in ("diverged", "nonfinite"):
        status = "diverged"
    else:
        status = "failed"
    out["status"] = status
    return out


def risk(values: Sequence[float], kind: str, alpha: float | None = None) -> float:
    """worst (max), mean, or cvar (mean of the worst ``ceil((1 - alpha) n)`` values)."""
    v = np.asarray([PENALTY if not math.isfinite(x) else x for x in values], dtype=float)
    if kind == "worst":
        return float(v.max())
    if kind == "mean":
        return float(v.mean())
    k = max(1, math.ceil((1.0 - float(alpha)) * v.size - 1e-9))
    return float(np.sort(v)[-k:].mean())


def summarize(rows: list[dict]) -> dict[str, float | int]:
    """Counts and worst / mean of every metric over finished runs (JSON-ready)."""
    out: dict[str, float | int] = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    out["runs"] = len(rows)
    out["not_stable"] = len(rows) - out["stable"]
    done = [r for r in rows if r["status"] in ("stable", "unstable")]
    for m in METRICS:
        vals = [float(r[m]) for r in done]
        out[f"worst_{m}"] = max(vals) if vals and len(done) == len(rows) else math.inf
        out[f"mean_{m}"] = float(np.mean(vals)) if vals else math.inf
    return out


def objectives(rows: list[dict], spec: TuneSpec) -> list[float]:
    """The trial's objective value(s): weighted metric sum per run, then the risk measure."""
    if spec.pareto:
        return [risk([r[m] for r in rows], spec.risk, spec.cvar_alpha) for m, _ in spec.minimize]
    per_run = [
        sum(w * (PENALTY if not math.isfinite(r[m]) else r[m]) for m, w in spec.minimize)
        for r in rows
    ]
    return [risk(per_run, spec.risk, spec.cvar_alpha)]


def constraints(rows: list[dict], spec: TuneSpec) -> list[float]:
    """Constraint values, feasible when every one is <= 0 (see module docstring)."""
    if rows and "robustness" in rows[0]:
        unfinished = sum(r["status"] not in ("stable", "unstable") for r in rows)
        if unfinished:
            return [float(unfinished)]
        return [-min(float(r["robustness"]) for r in rows)]
    bad = sum(r["status"] != "stable" for r in rows)
    if bad:
        stab = float(bad)
    else:
        ub = max(float(r["ultimate_bound"]) for r in rows)
        stab = math.log10(max(ub, 1e-300) / spec.stable_bound)
    out = [stab]
    if spec.max_abs_u is not None:
        u = max(float(r["max_abs_u"]) for r in rows)
        out.append(math.log10(min(u, PENALTY) / spec.max_abs_u) if bad == 0 else float(bad))
    return out
