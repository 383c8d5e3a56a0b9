"""Simulation results as data: time, 1-based named signals, status, metrics.

Signal names (docs/method.md: everything a user sees is 1-based):

=================  =============================================
``x{i}_{j}``       plant state x_{i,j} of (1)
``xhat{i}_{j}``    observer state \\hat x_{i,j} of (3)
``nubar{i}_{j}``   filter output \\bar nu_{i,j} of (16), j >= 2
``Pihat{i}``       adaptive estimate \\hat Pi_i of (26)
``u{i}``           control input u_i of (35)
``y{i}``           corrupted output y_i = phi_i(t) x_{i,1} of (1)
``phi{i}``         sensitivity phi_i(t)
=================  =============================================

A controller that has no such signal (``domination`` has no ``nubar`` or ``Pihat``) simply
does not carry the column.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SimulationError

#: status -> default message (failures are data with a message, one table).
STATUS_MESSAGES: dict[str, str] = {
    "ok": "integration reached the horizon",
    "diverged": "a signal left the divergence bound",
    "nonfinite": "a signal became NaN or infinite",
    "failed": "the integrator failed",
}

SETTLING_THRESHOLD = 0.02  #: |x_{i,1}| band for ``settling_time``
ULTIMATE_WINDOW = 5.0  #: seconds at the end of the run for ``ultimate_bound``

#: column groups in the CSV order required by the project
_COLUMN_GROUPS = ("x", "xhat", "nubar", "Pihat", "u", "y", "phi")


class SimulationFailed(SimulationError):
    """Raised by :meth:`SimulationResult.raise_for_status` for a run that did not finish."""

    def __init__(self, result: SimulationResult):
        super().__init__(result.message)
        self.result = result


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run.

    Attributes
    ----------
    scenario : str
        Scenario name.
    controllers : tuple of str
        Controller type per subsystem (``proposed``, ``nonadaptive``, ``domination``).
    orders : tuple of int
        n_i per subsystem.
    t : ndarray, shape (K,)
        Output times (the requested grid, cut at the failure time for a failed run).
    signals : dict of str -> ndarray, shape (K,)
        Named 1-based signals (see module docstring).
    status : str
        Key of :data:`STATUS_MESSAGES`.
    message : str
        Human-readable outcome; names subsystem, signal and time for failures.
    stats : dict
        Solver statistics: ``method``, ``rtol``, ``atol``, ``nfev``, ``steps``, ``wall_s``...
    info : dict
        Extra facts about the run (e.g. ``domination_L`` chosen by the gain rule).
    metrics : tuple of dict, optional
        Per-subsystem metrics of *every* subsystem computed while the run sampled its grid
        (the compiled backend; same keys and definitions as :meth:`summary`, equal to the
        recomputed ones up to rounding); :meth:`summary` returns them, so a result that
        stores only some signals (``simulate(..., signals=[...])``) still summarises all
        subsystems. ``None``: :meth:`summary` computes them from the signals.
    """

    scenario: str
    controllers: tuple[str, ...]
    orders: tuple[int, ...]
    t: np.ndarray
    signals: dict[str, np.ndarray]
    status: str = "ok"
    message: str = STATUS_MESSAGES["ok"]
    stats: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    failure: dict[str, Any] | None = None  #: subsystem, signal, time, value, cause
    metrics: tuple[dict[str, Any], ...] | None = None  #: precomputed summary() rows

    # ------------------------------------------------------------------ access
    @property
    def N(self) -> int:
        """Number of subsystems."""
        return len(self.orders)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def names(self) -> list[str]:
        """Signal names in CSV column order (without ``t``)."""
        return _ordered_names(self.signals.keys(), self.orders)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(
                f"no signal {name!r} in this result; available: {', '.join(self.names)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name == "t" or name in self.signals

    def raise_for_status(self) -> SimulationResult:
        """Return ``self`` if the run reached the horizon, else raise :class:`SimulationFailed`."""
        if not self.ok:
            raise SimulationFailed(self)
        return self

    # ------------------------------------------------------------------ metrics
    def summary(self) -> list[dict[str, Any]]:
        """Per-subsystem metrics.

        ``ultimate_bound``: max |x_{i,1}| over the last 5 s of the run;
        ``settling_time``: first time after which |x_{i,1}| stays <= 0.02 (``None`` if never);
        ``iae_x1``: integral of |x_{i,1}| (trapezoid on the output grid);
        ``max_abs_u``: max |u_i|; ``final_Pihat``: last \\hat Pi_i (``None`` if the controller
        has no adaptation).
        """
        if self.metrics is not None:
            return [dict(m) for m in self.metrics]
        return [self._subsystem_summary(i) for i in range(1, self.N + 1)]

    def _subsystem_summary(self, i: int) -> dict[str, Any]:
        t = self.t
        x1 = np.abs(self.signals[f"x{i}_1"])
        u = self.signals.get(f"u{i}")
        tail = t >= t[-1] - ULTIMATE_WINDOW if t.size else np.zeros(0, bool)
        outside = np.nonzero(x1 > SETTLING_THRESHOLD)[0]
        if not self.ok:
            settling = None
        elif outside.size == 0:
            settling = float(t[0])
        elif outside[-1] + 1 < t.size:
            settling = float(t[outside[-1] + 1])
        else:
            settling = None
        pihat = self.signals.get(f"Pihat{i}")
        return {
            "subsystem": i,
            "controller": self.controllers[i - 1],
            "ultimate_bound": float(x1[tail].max()) if t.size else math.nan,
            "settling_time": settling,
            "iae_x1": float(np.trapezoid(x1, t)) if t.size > 1 else 0.0,
            "max_abs_u": float(np.abs(u).max()) if u is not None and t.size else math.nan,
            "final_Pihat": float(pihat[-1]) if pihat is not None and t.size else None,
        }

    # ------------------------------------------------------------------ output
    def to_csv(self, path: str | Path) -> Path:
        """Write ``t`` then the signals in the order x, xhat, nubar, Pihat, u, y, phi.

        Atomic (:mod:`resilient_dsc._atomic`): a run killed while writing leaves the previous
        file or the complete new one.
        """
        from .._atomic import atomic_write

        path = Path(path)
        names = self.names
        data = np.column_stack([self.t] + [self.signals[n] for n in names]) if names else None
        with atomic_write(path, newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["t", *names])
            if data is not None:
                for row in data:
                    writer.writerow([repr(float(v)) for v in row])
        return path

    def to_dataframe(self):
        """Signals as a :class:`pandas.DataFrame` indexed by nothing, ``t`` first (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise ImportError(
                "to_dataframe needs pandas: pip install 'resilient-dsc[pandas]'"
            ) from exc
        return pd.DataFrame({"t": self.t, **{n: self.signals[n] for n in self.names}})

    def summary_dict(self) -> dict[str, Any]:
        """What ``summary.json`` holds: status, message, stats, info, per-subsystem metrics."""
        return {
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "status": self.status,
            "message": self.message,
            "failure": self.failure,
            "stats": self.stats,
            "info": self.info,
            "subsystems": self.summary(),
        }

    def write_summary(self, path: str | Path) -> Path:
        """Write :meth:`summary_dict` as ``summary.json`` (atomic, like :meth:`to_csv`)."""
        from .._atomic import write_text

        path = Path(path)
        write_text(path, json.dumps(_jsonable(self.summary_dict()), indent=2) + "\n")
        return path


def metrics_rows(values: np.ndarray, controllers, adaptive) -> tuple[dict[str, Any], ...]:
    """:meth:`SimulationResult.summary` rows from an (N, 5) array ``(ultimate_bound,
    settling_time, iae_x1, max_abs_u, final_Pihat)`` with NaN for "None" (compiled metrics);
    ``adaptive[i]``: subsystem i has a ``Pihat`` state."""
    rows = []
    for i, (ub, st, iae, mu, pihat) in enumerate(values.tolist()):
        rows.append(
            {
                "subsystem": i + 1,
                "controller": controllers[i],
                "ultimate_bound": ub,
                "settling_time": None if math.isnan(st) else st,
                "iae_x1": iae,
                "max_abs_u": mu,
                "final_Pihat": pihat if adaptive[i] else None,
            }
        )
    return tuple(rows)


def _ordered_names(names, orders: tuple[int, ...]) -> list[str]:
    """Sort signal names by (group, subsystem, state index) for the CSV layout."""
    pattern = re.compile(r"^([A-Za-z]+?)(\d+)(?:_(\d+))?$")

    def key(name: str):
        m = pattern.match(name)
        if not m or m.group(1) not in _COLUMN_GROUPS:
            return (len(_COLUMN_GROUPS), 0, 0, name)
        group, i, j = m.group(1), int(m.group(2)), int(m.group(3) or 0)
        return (_COLUMN_GROUPS.index(group), i, j, name)

    return sorted(names, key=key)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj
