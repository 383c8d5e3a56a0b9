"""SciPy reference integrator: the ``solve_ivp`` method classes driven step by step.

``solve_ivp`` itself is a thin driver around :class:`scipy.integrate.OdeSolver` objects
(RK45, DOP853, Radau, BDF, LSODA; here also Tsit5, a SciPy ``RungeKutta`` subclass of
:mod:`.tsit5`); this module drives the same objects with the same
rtol/atol/max_step semantics and the same dense-output sampling of the output grid, and adds
what a closed-loop study needs: a divergence check after every accepted step, a clear message
naming subsystem, signal and time, and the partial trajectory kept up to the failure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..integrators import method_names, reference_solver
from .options import SolverOptions

#: method name -> the scipy OdeSolver class this path drives (as solve_ivp's METHODS), for
#: every method of the registry that runs here (:mod:`resilient_dsc.integrators`)
METHODS = {name: reference_solver(name) for name in method_names("reference")}

#: methods only the compiled backend runs (the Rosenbrock-W integrator of sim/_fast)
COMPILED_ONLY_METHODS = tuple(m for m in method_names("compiled") if m not in METHODS)

#: the former name of :class:`~resilient_dsc.sim.options.SolverOptions` (one options value
#: for both backends; its defaults are the reference path's)
ReferenceOptions = SolverOptions


def failure_record(index: int | None, time: float, value: float | None, cause: str) -> dict:
    """The ``failure`` entry of a :class:`RawTrajectory` (state index, time, value, cause)."""
    return {"index": index, "time": time, "value": value, "cause": cause}


class _NonFinite(Exception):
    def __init__(self, t: float, index: int | None, value: float, cause: str | None = None):
        self.t, self.index, self.value = t, index, value
        self.cause = cause or "the derivative became NaN or infinite"

    def failure(self) -> dict:
        return failure_record(self.index, self.t, self.value, self.cause)


@dataclass
class RawTrajectory:
    """What an integrator returns: sampled times and states, outcome, statistics."""

    t: np.ndarray
    X: np.ndarray
    status: str
    failure: dict | None
    stats: dict


def integrate_reference(
    rhs, X0: np.ndarray, t_grid: np.ndarray, opts: SolverOptions, locate=None, progress=None
):
    """Integrate ``dX/dt = rhs(t, X)`` from ``t_grid[0]`` and sample on ``t_grid``.

    Returns a :class:`RawTrajectory`; on divergence or failure its arrays stop at the last
    good time (the failure state appended as the last row), ``failure`` holds
    ``{"index", "time", "value", "cause"}``. A math error raised while evaluating ``rhs``
    (``log(0)``, ``sqrt(-1)``, division by zero, overflow) ends the run as ``"nonfinite"``;
    ``locate(t, X)``, if given, names the state entry whose derivative failed;
    ``progress(t, t_end, nfev)``, if given, is called after every accepted step.
    """
    solver_class = reference_solver(opts.method)  # an InputError for a compiled-only method
    nfev = 0

    def fun(t, X):
        nonlocal nfev
        nfev += 1
        try:
            dX = rhs(t, X)
        except (ArithmeticError, ValueError) as exc:
            k = locate(t, X) if locate is not None else None
            raise _NonFinite(
                t, k, math.nan, f"{exc} while evaluating the right-hand side"
            ) from None
        if not np.isfinite(dX).all():
            k = int(np.nonzero(~np.isfinite(dX))[0][0])
            raise _NonFinite(t, k, float(dX[k]))
        return dX

    t0, t1 = float(t_grid[0]), float(t_grid[-1])
    K = t_grid.size
    out = np.empty((K, X0.size))
    out[0] = X0
    filled = 1
    failure = None
    status = "ok"
    start = time.perf_counter()
    steps = 0
    if t1 > t0:
        try:  # the constructor already evaluates fun (initial step selection)
            solver = solver_class(
                fun, t0, X0, t1, rtol=opts.rtol, atol=opts.atol, max_step=opts.max_step
            )
        except _NonFinite as exc:
            solver = None
            status = "nonfinite"
            failure = exc.failure()
        while solver is not None:
            try:
                message = solver.step()
            except _NonFinite as exc:
                status = "nonfinite"
                failure = exc.failure()
                break
            if solver.status == "failed":
                status = "failed"
                failure = failure_record(None, float(solver.t), None, str(message))
                break
            steps += 1
            t_new = solver.t
            if opts.max_nfev is not None and nfev > opts.max_nfev:
                status = "failed"
                failure = failure_record(
                    None,
                    float(t_new),
                    None,
                    f"more than max_nfev = {opts.max_nfev} right-hand-side calls",
                )
                break
            hi = np.searchsorted(t_grid, t_new, side="right")
            if hi > filled:
                sol = solver.dense_output()
                out[filled:hi] = sol(t_grid[filled:hi]).T
                filled = hi
            big = np.abs(solver.y)
            k = int(np.argmax(big))
            if not big[k] <= opts.divergence_bound:
                status = "diverged" if np.isfinite(big[k]) else "nonfinite"
                failure = failure_record(
                    k,
                    float(t_new),
                    float(solver.y[k]),
                    f"|value| exceeded the divergence bound {opts.divergence_bound:g}",
                )
                break
            if progress is not None:
                progress(float(t_new), t1, nfev)
            if solver.status == "finished":
                break
    wall = time.perf_counter() - start
    t_out = t_grid[:filled]
    X_out = out[:filled]
    if failure is not None and solver is not None:
        last_t = float(solver.t)
        if last_t > t_out[-1]:
            t_out = np.append(t_out, last_t)
            X_out = np.vstack([X_out, solver.y])
    stats = {
        "backend": "reference",
        "method": opts.method,
        "rtol": opts.rtol,
        "atol": opts.atol,
        "max_step": opts.max_step,
        "nfev": nfev,
        "steps": steps,
        "status": status,
        "wall_s": wall,
    }
    return RawTrajectory(t_out, X_out, status, failure, stats)
