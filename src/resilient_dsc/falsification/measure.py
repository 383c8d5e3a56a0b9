"""The continuous violation measure of one run (larger: worse; >= 0: the requirement fails).

For a run that reached the horizon, with ``ub`` the ultimate bound (max over subsystems of
max |x_{i,1}| over the last 5 s, see :meth:`SimulationResult.summary`) and ``u`` the peak
|u_i| over the run and the subsystems::

    v = max( log10(ub / stable_bound),  log10(u / max_abs_u) )      (second term optional)

clipped to ``[FLOOR, WORST]``: ``v = -2`` means the run stays 100 times inside the
requirement, ``v = 1`` ten times outside. A run that did not finish (diverged: a state past
the divergence bound or non-finite; failed: the integrator gave up, ``max_nfev``) scores
:data:`WORST`, the worst violation, so the optimiser is pulled towards it and never sees an
infinity. The *margin* of a search is ``-max v`` over its trials: positive when nothing
violated the requirement (the decades the worst profile found stays inside it).

With an STL formula (``[violation] stl``) the measure is minus the run's robustness rho
(:mod:`resilient_dsc.requirements`), in the formula's own units, clipped to
``[-STL_WORST, STL_WORST]``; an unfinished run scores ``STL_WORST``. A run violates the
requirement iff rho < 0 (v > 0), and the margin is the smallest robustness found.
"""

from __future__ import annotations

import math

from .spec import Violation

WORST = 10.0  #: a run that did not finish: ten decades past the bound
STL_WORST = 1e3  #: with an STL formula: an unfinished run, and the clip of -robustness
FLOOR = -12.0  #: ultimate bounds at the integrator's noise (1e-12 x bound) all score this


def _decades(value: float, bound: float) -> float:
    return math.log10(max(float(value), 1e-300) / bound)


def violation(row: dict, v: Violation) -> float:
    """The measure of one run's metrics row (:func:`resilient_dsc.tuning.objective.run_metrics`)."""
    if v.stl is not None:
        if row["status"] not in ("stable", "unstable"):
            return STL_WORST
        return min(STL_WORST, max(-STL_WORST, -float(row["robustness"])))
    if row["status"] not in ("stable", "unstable"):
        return WORST
    terms = [_decades(row["ultimate_bound"], v.stable_bound)]
    if v.max_abs_u is not None:
        terms.append(_decades(row["max_abs_u"], v.max_abs_u))
    m = max(terms)
    return WORST if not math.isfinite(m) else min(WORST, max(FLOOR, m))


def violated(row: dict, v: Violation) -> bool:
    """The requirement fails: not stable (unfinished, or ultimate bound >= bound), or |u| over;
    with an STL formula: unfinished, or robustness < 0."""
    if v.stl is not None:
        return row["status"] not in ("stable", "unstable") or float(row["robustness"]) < 0
    if row["status"] != "stable":
        return True
    return v.max_abs_u is not None and float(row["max_abs_u"]) > v.max_abs_u
