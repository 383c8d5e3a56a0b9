"""Honest validation: the chosen gains, the scenario's own and ``check --suggest``'s on the
held-out profiles, with the validation solver (the scenario's own tolerances by default)."""

from __future__ import annotations

import math

from ..control import ProposedGains
from ..errors import InputError
from ..scenarios.schema import Scenario
from .evaluate import RunSetup, run_jobs
from .objective import summarize
from .space import gain_table

CHUNK = 25  #: validation profiles per job (Dask task)
SUGGEST_MAX_NFEV = 200_000  #: budget of the nominal trial run of the --suggest gains


def run_candidates(
    setup: RunSetup, candidates: dict[str, list], variations: list[dict], client=None
) -> dict[str, list[dict]]:
    """Rows (one per profile) of every candidate gain set, in profile order."""
    jobs, owners = [], []
    for label, gains in candidates.items():
        table = gain_table(gains)
        for a in range(0, len(variations), CHUNK):
            jobs.append((table, variations[a : a + CHUNK]))
            owners.append(label)
    results = run_jobs(setup, jobs, client)
    out: dict[str, list[dict]] = {label: [] for label in candidates}
    for label, rows in zip(owners, results, strict=True):
        if isinstance(rows, str):
            raise RuntimeError(f"validation of {label} failed: {rows}")
        out[label].extend(rows)
    return out


def suggested_gains(scenario: Scenario, own: list, u_max: list[float]) -> tuple[list | None, str]:
    """``check --suggest`` gains (margin 1) on the A2 box of ``u_max``, or why there are none."""
    from ..theory import check, suggest_gains

    if not all(isinstance(g, ProposedGains) for g in own):
        return None, "check --suggest concerns the proposed controller only"
    try:
        report = check(scenario.with_gains(own), u_max=u_max, samples=1024, starts=4)
        sugg = suggest_gains(scenario.with_gains(own), report)
    except InputError as exc:
        return None, f"check --suggest refused: {exc}"
    gains = [s.controller for s in sugg.scenario.subsystems]
    return gains, sugg.describe().splitlines()[0]


def theorem_summary(scenario: Scenario, gains: list, u_max: list[float]) -> dict:
    """What ``check`` says about ``gains``: every evaluable condition that fails, A2, A3."""
    from ..theory import check

    if not all(isinstance(g, ProposedGains) for g in gains):
        return {"note": "Theorem 1 concerns the proposed controller only"}
    rep = check(scenario.with_gains(gains), u_max=u_max, samples=1024, starts=4)
    failing = [
        f"subsystem {s.index}: {c.name} ({c.value:.4g} vs {c.required:.4g})"
        for s in rep.subsystems
        for c in s.conditions
        if c.holds is False
    ]
    return {
        "all_hold": rep.all_hold,
        "failing": failing,
        "a2_holds": [s.a2_holds for s in rep.subsystems],
        "a3_holds": [bool(s.a3.holds) for s in rep.subsystems],
        "u_max": u_max,
    }


def nominal_probe(setup: RunSetup, gains: list, client=None) -> str | None:
    """None if the gains finish the scenario's own profile within a bounded budget, else why."""
    from dataclasses import replace

    solver = dict(setup.solver)
    solver["max_nfev"] = min(int(solver.get("max_nfev") or SUGGEST_MAX_NFEV), SUGGEST_MAX_NFEV)
    probe = replace(setup, solver=tuple(sorted(solver.items())))
    rows = run_jobs(probe, [(gain_table(gains), [{}])], client)[0]
    if isinstance(rows, str):
        return rows
    r = rows[0]
    if r["status"] in ("failed", "diverged"):
        return f"the nominal run did not finish: {r['message']}"
    return None


def table_row(label: str, rows: list[dict]) -> dict:
    """One line of the validation table (JSON-ready; None for a metric not defined)."""
    s = summarize(rows)

    def f(v):
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "gains": label,
        "runs": s["runs"],
        "not_stable": s["not_stable"],
        "unstable": s["unstable"],
        "diverged": s["diverged"],
        "failed": s["failed"],
        "worst_ultimate_bound": f(s["worst_ultimate_bound"]),
        "mean_ultimate_bound": f(s["mean_ultimate_bound"]),
        "worst_max_abs_u": f(s["worst_max_abs_u"]),
        "mean_max_abs_u": f(s["mean_max_abs_u"]),
        "worst_iae_x1": f(s["worst_iae_x1"]),
        "mean_iae_x1": f(s["mean_iae_x1"]),
        "worst_settling_time": f(s["worst_settling_time"]),
        "mean_settling_time": f(s["mean_settling_time"]),
    }


def compare_with_start(spec, tuned_rows: list[dict], start_rows: list[dict]) -> dict:
    """Do the starting gains dominate the tuned choice on the held-out profiles?

    Both are scored on the same held-out runs by the spec's own measures: the runs that break
    a constraint (:func:`~.verdict.failures`), then each objective of the spec with its risk
    measure (:func:`~.objective.objectives`). The starting gains *dominate* when they are no
    worse on every entry and better on one; then the choice is not an improvement and the
    starting gains stand (``tune`` and ``design`` hand them over instead).
    """
    from .objective import objectives
    from .verdict import failures

    def score(rows):
        return [float(failures(rows, spec.stable_bound, spec.max_abs_u))] + [
            float(v) for v in objectives(rows, spec)
        ]

    names = ["held-out runs breaking a constraint"] + [
        f"{spec.risk_label} {n}" for n in spec.objective_names
    ]
    t, s = score(tuned_rows), score(start_rows)
    dominates = all(a <= b for a, b in zip(s, t, strict=True)) and any(
        a < b for a, b in zip(s, t, strict=True)
    )
    worse = [n for n, a, b in zip(names, s, t, strict=True) if a < b]
    why = (
        "the starting gains are no worse on every held-out measure and better on "
        + ", ".join(
            f"{n} ({a:.4g} vs {b:.4g})" for n, a, b in zip(names, s, t, strict=True) if a < b
        )
        if dominates
        else "the tuned choice is better on at least one held-out measure"
        + (f" (the starting gains are better on {', '.join(worse)})" if worse else "")
    )
    return {
        "measures": names,
        "tuned": t,
        "start": s,
        "start_dominates": dominates,
        "why": why,
    }
