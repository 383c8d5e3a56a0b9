"""The health factor h_i(t) of a sensitivity fault, written once (plain Python, no Numba).

One function of a fault-table row ``[kind, time, p1..p4]`` (columns and kinds in
:mod:`.contract`) and the time: the reference real loop calls it through
:meth:`resilient_dsc.realloop.faults.StepFault.health` (and its siblings), the compiled
sampled-data loop runs the same code object compiled by Numba (:mod:`.jitlaws`, with NumPy's
``fmod`` for ``math.fmod``, the same C function), so the two cannot drift. The shapes are those
of :mod:`resilient_dsc.realloop.faults`:

* step ``[value, width]``: 1 before ``time``, then ``value`` (linearly over ``width`` s);
* ramp ``[rate, floor]``: ``1 - rate (t - time)`` from ``time`` on, held at ``floor``
  (NaN: no floor);
* dropout ``[period, duration, floor, width]``: ``floor`` on each window of ``duration`` s
  every ``period`` s from ``time``, with linear edges of ``width`` s inside the window.
"""

from __future__ import annotations

from math import fmod, isnan

from .contract import (
    FAULT_NONE,
    FAULT_RAMP,
    FAULT_STEP,
    FH_KIND,
    FH_P1,
    FH_P2,
    FH_P3,
    FH_P4,
    FH_TIME,
)


def fault_health(row, t):
    """``h(t)`` of the fault-table ``row`` (a sequence ``[kind, time, p1, p2, p3, p4]``)."""
    kind = row[FH_KIND]
    if kind == FAULT_NONE:
        return 1.0
    t0 = row[FH_TIME]
    if kind == FAULT_STEP:
        value = row[FH_P1]
        w = row[FH_P2]
        if t < t0:
            return 1.0
        if w > 0 and t < t0 + w:
            return 1.0 + (value - 1.0) * (t - t0) / w
        return value
    if kind == FAULT_RAMP:
        if t <= t0:
            return 1.0
        h = 1.0 - row[FH_P1] * (t - t0)
        floor = row[FH_P2]
        if isnan(floor):
            return h
        return max(floor, h)
    if t < t0:  # dropout
        return 1.0
    period = row[FH_P1]
    d = row[FH_P2]
    floor = row[FH_P3]
    w = row[FH_P4]
    s = fmod(t - t0, period)
    if s >= d:
        return 1.0
    if w > 0:
        if s < w:
            return 1.0 + (floor - 1.0) * s / w
        if s > d - w:
            return 1.0 + (floor - 1.0) * (d - s) / w
    return floor
