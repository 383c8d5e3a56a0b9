"""Compiled fast path: the whole closed loop and its integrator under Numba.

``simulate(..., backend="compiled")`` calls :func:`integrate_compiled`. What gets compiled:

* the plant psi_{i,j} and phi_i(t), generated from the scenario's safe expression trees
  (:mod:`._fast.codegen`: one loop per distinct expression shape, numbers and neighbour
  indices in tables, so interconnections are sparse and N = 10^4 compiles as fast as N = 3);
* the local controllers: the functions of :mod:`resilient_dsc.control.laws` themselves
  (``dsc_rhs``, ``dsc_init``, ``domination_rhs``), compiled by Numba — the same code the
  reference path runs;
* the integrator: SciPy's explicit Runge–Kutta pairs (RK23, RK45 = Dormand–Prince 5(4), DOP853)
  re-implemented in Numba with SciPy's step-size control, error norms and dense output, and the
  reference path's checks (divergence bound, non-finite values, RHS budget, partial trajectory).

Compiled artefacts are cached on disk keyed by a hash of the generated source (see
:mod:`._fast.modules`): the first run of a new expression shape compiles (a few seconds), later
processes load the machine code.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType

import numpy as np

from ..errors import InputError
from ..model.plant import Plant
from ._fast import codegen
from ._fast.modules import load_module, module_source
from ._fast.system import (
    COMPILED_METHODS,
    Layout,
    gain_array,
    layout,
    sensitivity_overrides,
    system_tuple,
    tableau,
)
from .closed_loop import ClosedLoop
from .reference import RawTrajectory, ReferenceOptions

#: driver status code -> (status, cause) in the reference path's vocabulary
STATUS_CODES: dict[int, tuple[str, str | None]] = {
    0: ("ok", None),
    1: ("diverged", None),
    2: ("nonfinite", "the derivative became NaN or infinite"),
    3: ("failed", "Required step size is less than spacing between numbers."),
    4: ("failed", None),
    5: ("nonfinite", None),
}


@dataclass(frozen=True)
class CompiledPlant:
    """A plant's generated module and its tables."""

    module: ModuleType
    psi: codegen.PlantTables
    phi: codegen.PlantTables
    n_shapes: int


@lru_cache(maxsize=16)
def compile_plant(plant: Plant) -> CompiledPlant:
    """Generate (or fetch from the disk cache) the compiled module of ``plant``."""
    psi_g = codegen.psi_groups(plant)
    phi_g = codegen.phi_groups(plant)
    module = load_module(module_source(codegen.plant_source(psi_g, phi_g)))
    return CompiledPlant(
        module, codegen.tables(psi_g), codegen.tables(phi_g), len(psi_g) + len(phi_g)
    )


def require_method(method: str) -> None:
    if method not in COMPILED_METHODS:
        raise InputError(
            f"method: the compiled backend runs {', '.join(COMPILED_METHODS)} (explicit "
            f"Runge-Kutta), got {method!r}; use backend='reference' for {method}"
        )


def failure_dict(code: int, fidx: float, ftime: float, fval: float, opts: ReferenceOptions):
    """The reference path's ``failure`` dict for a driver outcome (None when ok)."""
    status, cause = STATUS_CODES[code]
    if status == "ok":
        return None
    if code in (1, 5):
        cause = f"|value| exceeded the divergence bound {opts.divergence_bound:g}"
    if code == 4:
        cause = f"more than max_nfev = {opts.max_nfev} right-hand-side calls"
    idx = int(fidx) if fidx >= 0 else None
    value = float(fval) if idx is not None else None
    return {"index": idx, "time": float(ftime), "value": value, "cause": cause}


@dataclass(frozen=True)
class Prepared:
    """Everything the driver needs for one closed loop."""

    plant: CompiledPlant
    layout: Layout
    S: tuple
    x0: np.ndarray


def prepare(plant: Plant, gains: list, u_max: np.ndarray | None = None) -> Prepared:
    """Compile ``plant`` and pack it with ``gains``; ``u_max`` (N,) saturates the plant input."""
    cp = compile_plant(plant)
    lay = layout(plant, gains)
    umax = np.full(plant.N, np.inf) if u_max is None else np.asarray(u_max, dtype=np.float64)
    S = system_tuple(cp.psi, cp.phi, lay, gain_array(gains), sensitivity_overrides(plant.N), umax)
    return Prepared(cp, lay, S, np.asarray(plant.x0, dtype=np.float64))


def driver_args(opts: ReferenceOptions) -> tuple:
    """``(rtol, atol, max_step, bound, max_nfev, tab)`` for the compiled driver."""
    require_method(opts.method)
    max_nfev = -1 if opts.max_nfev is None else int(opts.max_nfev)
    return (
        float(opts.rtol),
        float(opts.atol),
        float(opts.max_step),
        float(opts.divergence_bound),
        max_nfev,
        tableau(opts.method),
    )


def integrate_compiled(loop: ClosedLoop, t_grid: np.ndarray, opts: ReferenceOptions):
    """Integrate ``loop`` on ``t_grid`` with the compiled driver; returns a RawTrajectory.

    Same contract as :func:`~resilient_dsc.sim.reference.integrate_reference`: the states on
    the grid (the layout of ``ClosedLoop``), cut at a failure with the failure state appended,
    ``status`` in ``ok / diverged / nonfinite / failed`` and ``failure`` naming the state index,
    time, value and cause.
    """
    args = driver_args(opts)
    gains = [c.gains for c in loop.controllers]
    prep = prepare(loop.plant, gains)
    if prep.layout.n_states != loop.n_states:
        raise RuntimeError("compiled layout disagrees with ClosedLoop (report this bug)")
    t_grid = np.ascontiguousarray(t_grid, dtype=np.float64)
    store = np.arange(loop.n_states, dtype=np.int64)
    fresh = not prep.plant.module.run_one.signatures
    start = time.perf_counter()
    T, Xs, _U, rows, code, fidx, ftime, fval, nfev, steps, rej, _y = prep.plant.module.run_one(
        prep.S, prep.x0, t_grid, store, *args, False
    )
    wall = time.perf_counter() - start
    status = STATUS_CODES[int(code)][0]
    stats = {
        "backend": "compiled",
        "method": opts.method,
        "rtol": opts.rtol,
        "atol": opts.atol,
        "max_step": opts.max_step,
        "nfev": int(nfev),
        "steps": int(steps),
        "rejected": int(rej),
        "status": status,
        "wall_s": wall,
        "first_call_in_process": fresh,
    }
    failure = failure_dict(int(code), fidx, ftime, fval, opts)
    return RawTrajectory(T[:rows].copy(), Xs[:rows].copy(), status, failure, stats)


__all__ = ["COMPILED_METHODS", "compile_plant", "integrate_compiled"]
