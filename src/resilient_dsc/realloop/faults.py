"""Sensitivity faults beyond sinusoids: step, ramp (drift) and intermittent dropout.

A fault is a *health factor* ``h_i(t)`` that multiplies the scenario's base sensitivity::

    phi_i(t) = h_i(t) * phi0_i(t),        h_i(t) = 1 before the fault starts

so "the sensor keeps 40 % of its gain" is ``value = 0.4`` whatever ``phi0_i`` is. The three
shapes (``t0`` = ``time``, ``w`` = ``width``, ``w = 0`` means an ideal jump):

* ``step``: ``h`` goes from 1 to ``value`` at ``t0`` (linearly over ``[t0, t0 + w]``);
* ``ramp``: ``h = 1 - rate (t - t0)`` for ``t >= t0``, held at ``floor`` once it reaches it
  (no floor: the drift continues; it can cross zero, which violates A3);
* ``dropout``: ``h = floor`` on ``[t0 + k P, t0 + k P + d)``, ``k = 0, 1, ...`` (``P`` = ``period``,
  ``d`` = ``duration``), 1 elsewhere; with ``w > 0`` each edge is a linear ramp of length ``w``
  inside the dropout window.

Faults are plain data evaluated by the real-loop integrators (no expression parser, no
eval): ``health(t)`` of every shape is the one function
:func:`resilient_dsc.sim._fast.health.fault_health` of the fault's row ``[kind, time,
p1..p4]`` (:meth:`StepFault.table_row`), which the compiled sampled-data loop runs too.
:func:`fault_bounds` gives the A3 quantities (docs/method.md §1) of the faulted
sensitivity over a horizon for the checker in :mod:`resilient_dsc.theory`: ``phi_lo``,
``phi_hi`` and the largest ``|dphi/dt|``. An ideal jump (``width = 0``) has ``|dphi/dt| = inf``
at the jump: A3 is violated in the strict sense, and the bound says so."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..sim._fast.contract import FAULT_DROPOUT, FAULT_RAMP, FAULT_STEP
from ..sim._fast.health import fault_health

FAULT_TYPES = ("step", "ramp", "dropout")


def _finite(name: str, v: float) -> float:
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    return v


@dataclass(frozen=True)
class StepFault:
    """``h`` drops from 1 to ``value`` at ``time`` (over ``width`` seconds if ``width > 0``)."""

    time: float  #: t0 >= 0, s
    value: float  #: health after the fault (phi = value * phi0)
    width: float = 0.0  #: length of the linear transition, s (0: ideal jump)

    def __post_init__(self) -> None:
        if not _finite("time", self.time) >= 0:
            raise ValueError(f"time: must be >= 0 s, got {self.time}")
        _finite("value", self.value)
        if not _finite("width", self.width) >= 0:
            raise ValueError(f"width: must be >= 0 s, got {self.width}")

    kind = "step"

    def table_row(self) -> tuple[float, ...]:
        """The fault-table row ``[kind, time, value, width, 0, 0]`` (see ``sim._fast.contract``)."""
        return (FAULT_STEP, float(self.time), float(self.value), float(self.width), 0.0, 0.0)

    def health(self, t: float) -> float:
        """``h(t)`` (:func:`~resilient_dsc.sim._fast.health.fault_health` of the row)."""
        return fault_health(self.table_row(), t)

    def bounds(self, horizon: float) -> tuple[float, float, float]:
        """``(h_min, h_max, max |dh/dt|)`` on ``[0, horizon]`` (exact)."""
        if horizon < self.time:
            return 1.0, 1.0, 0.0
        end = self.time + self.width
        h_end = self.health(min(horizon, end)) if self.width > 0 else self.value
        lo, hi = min(1.0, h_end), max(1.0, h_end)
        if self.value == 1.0:
            rate = 0.0
        else:
            rate = abs(self.value - 1.0) / self.width if self.width > 0 else math.inf
        return lo, hi, rate


@dataclass(frozen=True)
class RampFault:
    """Drift ``h = 1 - rate (t - time)`` from ``time`` on, held at ``floor`` if given."""

    time: float  #: t0 >= 0, s
    rate: float  #: loss of health per second (> 0: the gain decays)
    floor: float | None = None  #: the value at which the drift stops (< 1), or None

    kind = "ramp"

    def __post_init__(self) -> None:
        if not _finite("time", self.time) >= 0:
            raise ValueError(f"time: must be >= 0 s, got {self.time}")
        if not _finite("rate", self.rate) > 0:
            raise ValueError(f"rate: must be > 0 (health lost per second), got {self.rate}")
        if self.floor is not None and not _finite("floor", self.floor) < 1:
            raise ValueError(f"floor: must be < 1 (the health the drift ends at), got {self.floor}")

    def table_row(self) -> tuple[float, ...]:
        """The fault-table row ``[kind, time, rate, floor (NaN: none), 0, 0]``."""
        floor = math.nan if self.floor is None else float(self.floor)
        return (FAULT_RAMP, float(self.time), float(self.rate), floor, 0.0, 0.0)

    def health(self, t: float) -> float:
        return fault_health(self.table_row(), t)

    def bounds(self, horizon: float) -> tuple[float, float, float]:
        if horizon <= self.time:
            return 1.0, 1.0, 0.0
        return self.health(horizon), 1.0, self.rate


@dataclass(frozen=True)
class DropoutFault:
    """Intermittent loss: ``h = floor`` for ``duration`` s every ``period`` s from ``time``."""

    time: float  #: start of the first dropout, s
    period: float  #: P > 0, s
    duration: float  #: d in (0, P], s
    floor: float = 0.0  #: health during a dropout
    width: float = 0.0  #: linear edges of this length inside each window (0: jumps)

    kind = "dropout"

    def __post_init__(self) -> None:
        if not _finite("time", self.time) >= 0:
            raise ValueError(f"time: must be >= 0 s, got {self.time}")
        if not _finite("period", self.period) > 0:
            raise ValueError(f"period: must be > 0 s, got {self.period}")
        if not 0 < _finite("duration", self.duration) <= self.period:
            raise ValueError(
                f"duration: must be in (0, period = {self.period}] s, got {self.duration}"
            )
        _finite("floor", self.floor)
        if not 0 <= _finite("width", self.width) <= self.duration / 2:
            raise ValueError(
                f"width: must be in [0, duration/2 = {self.duration / 2}] s, got {self.width}"
            )

    def table_row(self) -> tuple[float, ...]:
        """The fault-table row ``[kind, time, period, duration, floor, width]``."""
        return (
            FAULT_DROPOUT,
            float(self.time),
            float(self.period),
            float(self.duration),
            float(self.floor),
            float(self.width),
        )

    def health(self, t: float) -> float:
        return fault_health(self.table_row(), t)

    def bounds(self, horizon: float) -> tuple[float, float, float]:
        if horizon < self.time:
            return 1.0, 1.0, 0.0
        reach = min(horizon - self.time, self.width)  # how deep the first window gets
        h_deep = self.health(self.time + reach) if self.width > 0 else self.floor
        if horizon - self.time >= self.width:
            h_deep = self.floor
        lo, hi = min(1.0, h_deep), max(1.0, h_deep)
        if self.floor == 1.0:
            rate = 0.0
        else:
            rate = abs(self.floor - 1.0) / self.width if self.width > 0 else math.inf
        return lo, hi, rate


Fault = StepFault | RampFault | DropoutFault

#: fault type name -> class (registry)
FAULTS: dict[str, type] = {"step": StepFault, "ramp": RampFault, "dropout": DropoutFault}


@dataclass(frozen=True)
class SensitivityBounds:
    """A3 quantities of one sensitivity over ``[0, horizon]`` (docs/method.md §1)."""

    phi_lo: float  #: lower bound of phi_i(t)
    phi_hi: float  #: upper bound of phi_i(t)
    dphi_hi: float  #: bound of |dphi_i/dt| (inf for an ideal jump)

    @property
    def a3_holds(self) -> bool:
        """``0 < phi_lo`` and ``dphi_hi`` finite: A3 can hold with these bounds."""
        return self.phi_lo > 0 and math.isfinite(self.dphi_hi)


def fault_bounds(
    fault: Fault | None,
    horizon: float,
    base: tuple[float, float, float] = (1.0, 1.0, 0.0),
) -> SensitivityBounds:
    """A3 bounds of ``phi = h * phi0`` on ``[0, horizon]``.

    Parameters
    ----------
    fault : StepFault, RampFault, DropoutFault or None
        The fault (None: ``h = 1``).
    horizon : float
        End of the interval, s.
    base : (phi0_lo, phi0_hi, dphi0_hi)
        A3 bounds of the base sensitivity ``phi0`` with ``phi0_lo > 0`` (default: ideal sensor
        ``phi0 = 1``); see :func:`base_bounds` for sampled values from a scenario.

    Returns
    -------
    SensitivityBounds
        ``phi_lo = min(h_lo phi0_lo, h_lo phi0_hi)``, ``phi_hi = max(h_hi phi0_hi, h_hi phi0_lo)``
        and, by the product rule, ``|dphi| <= max|dh| phi0_hi + max|h| dphi0_hi``: exact for
        ``phi0 = 1``, otherwise valid (possibly conservative) bounds.
    """
    p_lo, p_hi, dp = (float(v) for v in base)
    if not 0 < p_lo <= p_hi:
        raise ValueError(f"base: need 0 < phi0_lo <= phi0_hi, got {base}")
    if fault is None:
        return SensitivityBounds(p_lo, p_hi, dp)
    h_lo, h_hi, dh = fault.bounds(float(horizon))
    lo = min(h_lo * p_lo, h_lo * p_hi)
    hi = max(h_hi * p_hi, h_hi * p_lo)
    h_abs = max(abs(h_lo), abs(h_hi))
    d = math.inf if math.isinf(dh) and p_hi > 0 else dh * p_hi + h_abs * dp
    return SensitivityBounds(lo, hi, d)


def base_bounds(plant, i: int, horizon: float, samples: int = 20_001) -> tuple[float, float, float]:
    """``(phi0_lo, phi0_hi, max |dphi0/dt|)`` of subsystem ``i`` (1-based), sampled densely.

    Uses the plant's generated ``phi`` and its symbolic derivative on ``samples`` points of
    ``[0, horizon]``: a measured value, not a proof (pass rigorous bounds where known).
    """
    import numpy as np

    ts = np.linspace(0.0, float(horizon), int(samples))
    phi = np.empty((ts.size, plant.N))
    dphi = np.empty_like(phi)
    for r, t in enumerate(ts):
        phi[r], dphi[r] = plant.phi(float(t))
    col, dcol = phi[:, i - 1], np.abs(dphi[:, i - 1])
    return float(col.min()), float(col.max()), float(dcol.max())
