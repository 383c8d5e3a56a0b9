"""A3 check: ``0 < min phi_i <= phi_i(t) <= max phi_i`` and ``max |dphi_i/dt|`` on [0, T].

Dense sampling (``max(20001, 1000 T + 1)`` points, vectorised) finds candidate extremes; each
of the best few grid extremes is refined with :func:`scipy.optimize.minimize_scalar` (bounded,
between its grid neighbours). ``dphi_i/dt`` is the symbolic derivative
(:func:`resilient_dsc.expr.diff`), as in the plant's generated code.

A ``phi_i`` that touches or crosses zero (``min phi_i <= TOUCH_TOL``) or is not finite somewhere
is refused with :class:`A3Error`, naming the subsystem and the time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from ..errors import InputError
from ..expr import Expr, diff
from .vector import evaluate_array

TOUCH_TOL = 1e-9  #: min phi_i <= this counts as touching zero
REFINE = 8  #: grid extremes refined per quantity


class A3Error(InputError):
    """phi_i(t) violates A3's positivity (or is not finite): ``FILE: FIELD: message``."""


@dataclass(frozen=True)
class A3Bounds:
    """Extremes of ``phi_i`` and ``|dphi_i/dt|`` over ``[0, T]`` (docs/method.md §1, A3)."""

    i: int
    phi_min: float
    t_phi_min: float
    phi_max: float
    t_phi_max: float
    dphi_max: float  #: max |d phi_i / dt|
    t_dphi_max: float
    #: A3 bounds of the faulted sensitivity h_i(t) phi_i(t) when the scenario has a sensor
    #: fault (``realloop.fault_bounds``): type, phi_lo, phi_hi, dphi_hi, a3_holds
    fault: dict | None = None

    @property
    def holds(self) -> bool:
        return self.phi_min > TOUCH_TOL and (self.fault is None or bool(self.fault["a3_holds"]))

    def to_dict(self) -> dict:
        return {
            "phi_min": self.phi_min,
            "t_phi_min": self.t_phi_min,
            "phi_max": self.phi_max,
            "t_phi_max": self.t_phi_max,
            "dphi_max": self.dphi_max,
            "t_dphi_max": self.t_dphi_max,
            "a3_fault": self.fault,
            "a3_holds": self.holds,
        }


def _values(expr: Expr, t: np.ndarray) -> np.ndarray:
    return evaluate_array(expr, {"t": t}, t.size)


def _refine(f, t: np.ndarray, v: np.ndarray, sign: float) -> tuple[float, float]:
    """Best of ``sign * f`` (minimised) over the grid, refined between grid neighbours."""
    order = np.argsort(sign * v)[:REFINE]
    best_t, best_v = float(t[order[0]]), float(v[order[0]])
    for k in order:
        a, b = t[max(k - 1, 0)], t[min(k + 1, t.size - 1)]
        if b <= a:
            continue
        res = minimize_scalar(
            lambda s: sign * f(s), bounds=(a, b), method="bounded", options={"xatol": 1e-12}
        )
        val = f(float(res.x))
        if np.isfinite(val) and sign * val < sign * best_v:
            best_t, best_v = float(res.x), float(val)
    return best_t, best_v


def _first_touch(f, t: np.ndarray, v: np.ndarray) -> float:
    """Earliest time with ``phi <= TOUCH_TOL``: a root between grid points (crossing) or a
    refined grid local minimum (touching), whichever comes first."""
    below = np.flatnonzero(v <= TOUCH_TOL)
    t_cross = float(t[below[0]]) if below.size else float("inf")
    if below.size and below[0] > 0:
        k = below[0]
        t_cross = float(brentq(lambda s: f(s) - TOUCH_TOL, t[k - 1], t[k], xtol=1e-14))
    inner = np.flatnonzero((v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:])) + 1
    for k in inner:
        if t[k - 1] >= t_cross:
            break
        res = minimize_scalar(
            f, bounds=(t[k - 1], t[k + 1]), method="bounded", options={"xatol": 1e-12}
        )
        if f(float(res.x)) <= TOUCH_TOL:
            return min(float(res.x), t_cross)
    return t_cross


def sensitivity_bounds(
    phi: Expr, i: int, horizon: float, *, source: str = "<scenario>", points: int | None = None
) -> A3Bounds:
    """A3 extremes of ``phi_i`` over ``[0, horizon]``.

    Raises
    ------
    A3Error
        ``phi_i`` not finite somewhere, or ``min phi_i <= TOUCH_TOL`` (touching or crossing 0).
    """
    n = points or max(20001, int(1000 * horizon) + 1)
    t = np.linspace(0.0, horizon, n)
    dphi = diff(phi, "t")
    v = _values(phi, t)
    field = f"subsystems[{i}].sensitivity"
    bad = ~np.isfinite(v)
    if bad.any():
        tb = float(t[np.argmax(bad)])
        raise A3Error(
            f"{source}: {field}: phi_{i}(t) is not finite at t = {tb:.6g} s; A3 needs a "
            "bounded, positive phi_i on [0, T]"
        )
    dv = np.abs(_values(dphi, t))

    def f(s: float) -> float:
        return float(_values(phi, np.array([s]))[0])

    def g(s: float) -> float:
        return float(abs(_values(dphi, np.array([s]))[0]))

    t_min, v_min = _refine(f, t, v, 1.0)
    t_max, v_max = _refine(f, t, v, -1.0)
    if np.isfinite(dv).all():
        t_d, v_d = _refine(g, t, dv, -1.0)
    else:
        t_d, v_d = float(t[np.argmax(~np.isfinite(dv))]), float("inf")
    if v_min <= TOUCH_TOL:
        t_first = _first_touch(f, t, v)
        raise A3Error(
            f"{source}: {field}: phi_{i}(t) reaches {v_min:.6g} <= 0 at t = {t_min:.6g} s "
            f"(first at t = {t_first:.6g} s); A3 needs phi_{i}(t) > 0 on the whole horizon: "
            "a sensitivity that touches or crosses zero loses the output (and its sign)"
        )
    return A3Bounds(i, v_min, t_min, v_max, t_max, v_d, t_d)
