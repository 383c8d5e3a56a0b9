"""The automatic choice of the integrator, in one place.

:func:`~resilient_dsc.sim.simulate.choose_path` (a ``simulate`` call that names no backend or
method) and :func:`~resilient_dsc.sim.batch.simulate_batch` /
:func:`~resilient_dsc.sim.batch.batch_method` (a batch that names none) both take their method
from here: the loop's rule (:func:`choose_method`), which method stands in when the compiled
backend cannot run (:func:`fallback`), and when and how a large compiled batch measures the
multistep method against it (:func:`probe_applies`, :func:`probe_picks`,
:func:`probe_verdict`). The methods' capabilities come from the registry
(:mod:`resilient_dsc.integrators`); the measurements behind the numbers are in
docs/performance.md and docs/multistep.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..control import ProposedGains
from ..integrators import REGISTRY, method_names
from .closed_loop import ClosedLoop
from .options import SolverOptions

#: explicit pair of the automatic choice, and the one for tight tolerances (rtol below
#: ``TIGHT_RTOL``: DOP853's 8th order takes fewer calls there)
AUTO_EXPLICIT, AUTO_EXPLICIT_TIGHT, TIGHT_RTOL = "RK45", "DOP853", 1e-8
#: the stiff method of the automatic choice: taken when an explicit pair would need more than
#: ``STIFF_STEPS`` steps for stability alone (``T * lambda_fast / stability``), with at most
#: ``STIFF_MAX_STATES`` states (one dense LU per step)
AUTO_STIFF, STIFF_STEPS, STIFF_MAX_STATES = "ROS34PW2", 2000, 64
#: the explicit pair's stability interval on the negative real axis (|h lambda| <= ~3.3)
RK45_STABILITY = REGISTRY[AUTO_EXPLICIT].stability

#: compiled batches of at least this many runs with no method named and no gain variations
#: measure the multistep method against the automatic choice on PROBE_RUNS of their own runs
#: (<= 12% extra runs); with gains varying (tune) the explicit pair stays: measured on
#: tuning/example2.toml, LSODA chosen this way made the search 40% slower (stiff trial gains)
PROBE_MIN_RUNS = 64
PROBE_RUNS = 4
PROBE_GAIN = 0.8  #: LSODA must need at most this share of the calls on every probed run
PROBE_METHOD = "LSODA"  #: the multistep method a large batch measures
PROBED = ("RK45", "DOP853")  #: the explicit choices the multistep method is measured against

assert {AUTO_EXPLICIT, AUTO_EXPLICIT_TIGHT, *PROBED} <= set(method_names("compiled", "reference"))
assert {AUTO_STIFF, PROBE_METHOD} <= set(method_names("batch"))


@dataclass(frozen=True)
class PathChoice:
    """What the automatic choice runs (``backend``, ``method``), why, and a fallback note."""

    backend: str
    method: str
    reason: str
    note: str | None = None


def fast_filter_rate(loop: ClosedLoop) -> float:
    """The fastest filter rate ``max 1/kappa_{i,j}`` of the proposed controllers (16): the
    stiffness the controllers add to the loop (0 when no controller has filters)."""
    rates = [
        1.0 / k
        for c in loop.controllers
        if isinstance(c.gains, ProposedGains)
        for k in c.gains.kappa
        if k > 0
    ]
    return max(rates, default=0.0)


def explicit_choice(opts: SolverOptions) -> str:
    """The explicit pair of the automatic choice at ``opts.rtol``."""
    return AUTO_EXPLICIT_TIGHT if opts.rtol < TIGHT_RTOL else AUTO_EXPLICIT


def choose_method(loop: ClosedLoop, opts: SolverOptions, t_grid: np.ndarray) -> tuple[str, str]:
    """The method of the automatic choice for a call that names none, and why: the explicit
    pair (:func:`explicit_choice`), unless the loop is so stiff that it would be step-limited
    by stability, ``T * lambda_fast / 3.3 > 2000`` steps with ``lambda_fast = max 1/kappa``
    (:func:`fast_filter_rate`) and at most 64 states: then the Rosenbrock-W method ROS34PW2.
    ``simulate`` and ``simulate_batch`` use the same rule, so a batch run takes the steps of
    the same run through ``simulate``."""
    T = float(t_grid[-1] - t_grid[0])
    lam = fast_filter_rate(loop)
    stab_steps = T * lam / RK45_STABILITY
    if stab_steps > STIFF_STEPS and loop.n_states <= STIFF_MAX_STATES:
        why = f"stiff loop (1/kappa = {lam:g}: ~{stab_steps:.0f} explicit steps for stability)"
        return AUTO_STIFF, why
    method = explicit_choice(opts)
    why = (
        f"{loop.n_states} states, too many for the dense LU of {AUTO_STIFF}"
        if stab_steps > STIFF_STEPS
        else f"not stiff enough for {AUTO_STIFF} (~{stab_steps:.0f} explicit steps for stability)"
    ) + f", rtol {opts.rtol:g}"
    return method, why


def fallback(method: str, opts: SolverOptions) -> tuple[str, str] | None:
    """``(method, why)`` that the automatic choice runs instead of ``method`` on the
    reference path (None: ``method`` runs there)."""
    if REGISTRY[method].has("reference"):
        return None
    return explicit_choice(opts), f"{method} needs the compiled backend"


def probe_applies(
    method: str, backend: str, n_runs: int, trajectories: bool, variations: Sequence
) -> bool:
    """Whether a batch of ``variations`` measures :data:`PROBE_METHOD` against its
    ``method``: compiled, no trajectories, at least :data:`PROBE_MIN_RUNS` runs, no gain
    variations (LSODA's cost moves with the gains) and ``method`` one of :data:`PROBED`."""
    big = backend == "compiled" and not trajectories and n_runs >= PROBE_MIN_RUNS
    fixed_gains = not any("gains" in v for v in variations)
    return big and fixed_gains and method in PROBED


def probe_picks(n_runs: int) -> list[int]:
    """The runs a probe measures: :data:`PROBE_RUNS` evenly spaced ones (so their gains,
    profiles and initial states)."""
    R = n_runs
    return sorted({round(k * (R - 1) / (PROBE_RUNS - 1)) for k in range(PROBE_RUNS)})


def probe_budget(calls: Sequence[int]) -> int:
    """The right-hand-side budget of a probed multistep run: ``PROBE_GAIN`` times the most
    calls the explicit pair needed on a probed run (a losing probe costs about one run)."""
    return int(PROBE_GAIN * max(calls))


def probe_verdict(
    method: str, why: str, calls: Sequence[int], multi: Sequence[int | None]
) -> tuple[str, str]:
    """``(method, why)`` after a probe: :data:`PROBE_METHOD` when it reached the tolerances on
    every probed run (``multi``: its calls, None where not ok) with at most
    :data:`PROBE_GAIN` of ``method``'s ``calls`` on each; else ``method``, the measurement
    appended to ``why``."""
    wins = all(m is not None and m <= PROBE_GAIN * c for m, c in zip(multi, calls, strict=True))
    seen = f"on {len(calls)} runs of the batch: {sum(calls):,} RHS calls with {method}"
    if wins:
        return PROBE_METHOD, (
            f"fewer RHS calls than {method} {seen}, {sum(multi):,} with {PROBE_METHOD}"
        )
    return method, (
        f"{why}; {PROBE_METHOD} measured {seen}, not <= {PROBE_GAIN:g}x on every run with "
        f"{PROBE_METHOD}"
    )


__all__ = [
    "PathChoice",
    "choose_method",
    "explicit_choice",
    "fallback",
    "fast_filter_rate",
    "probe_applies",
    "probe_picks",
    "probe_verdict",
]
