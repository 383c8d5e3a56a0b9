"""Pack a closed loop into the arrays the compiled driver reads (layouts in :mod:`.contract`).

Controller parameters ``CP`` per subsystem, starting at its offset ``o`` (the fields and
their order: :data:`.contract.CP_FIELDS`, read by the engine as ``CP_*``):

* proposed / nonadaptive (kind 0), length ``4 + 5n``:
  ``D, delta, rho, sigma, Pihat0, b[n], alpha[n], kappa[n-1], kbar[n], xhat0[n]``
  (``rho = Pihat0 = 0`` for ``nonadaptive``, as :class:`~resilient_dsc.control.ProposedController`);
* domination (kind 1), length ``1 + 3n``: ``L, a[n], c[n], xhat0[n]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...control import DominationGains, Gains, ProposedGains
from ...integrators import get_method, load_object, method_names
from ...model.plant import Plant
from .codegen import PlantTables
from .contract import (
    CP_FIELDS,
    KIND_DOMINATION,
    KIND_DSC,
    LAYOUT_COLUMNS,
    PH_AMP,
    PH_COLUMNS,
    PH_MODE,
    PH_SCALE,
    TABLEAU_RECORDS,
    RKTableau,
)
from .sparsity import jacobian_colouring

#: methods the compiled driver runs (the registry's, :mod:`resilient_dsc.integrators`): the
#: explicit pairs (tableaux read from their SciPy ``RungeKutta`` classes), the Rosenbrock-W
#: method of rosenbrock_src and the Adams/BDF method LSODA of multistep_src
COMPILED_METHODS = method_names("compiled")


def gain_vector(g: Gains) -> list[float]:
    """One subsystem's slice of ``CP`` (see module docstring)."""
    if isinstance(g, ProposedGains):
        kind = KIND_DSC
        values = {f: getattr(g, f) for f in ("D", "delta", "sigma", "b", "alpha", "kappa")}
        values.update(kbar=g.kbar, xhat0=g.xhat0)
        values["rho"] = g.rho if g.adaptive else 0.0
        values["Pihat0"] = g.Pihat0 if g.adaptive else 0.0
    elif isinstance(g, DominationGains):
        if g.L is None:
            raise ValueError("DominationGains.L is None: choose L first (sim.gain_rule)")
        kind = KIND_DOMINATION
        values = {"L": g.L, "a": g.a, "c": g.c, "xhat0": g.xhat0}
    else:
        raise TypeError(f"unknown gains {g!r}")
    out: list[float] = []
    for name, (per_n, _) in CP_FIELDS[kind]:
        out.extend(values[name] if per_n else [values[name]])
    return out


def controller_size(g: Gains) -> int:
    """Length of the controller state (2n proposed, n domination)."""
    return 2 * g.n if isinstance(g, ProposedGains) else g.n


@dataclass(frozen=True)
class Layout:
    """Integer structure of a closed loop: ``sysint`` (N, 6) and the state size."""

    sysint: np.ndarray
    n_states: int
    cp_size: int


def layout(plant: Plant, gains: list[Gains]) -> Layout:
    off = plant.offsets
    rows, c0, o = [], plant.n_states, 0
    for i, g in enumerate(gains):
        size = controller_size(g)
        kind = KIND_DSC if isinstance(g, ProposedGains) else KIND_DOMINATION
        row = {"n": plant.orders[i], "plant": off[i], "ctrl_start": c0, "ctrl_end": c0 + size}
        row.update(kind=kind, cp=o)
        rows.append([row[c] for c in LAYOUT_COLUMNS])
        c0 += size
        o += len(gain_vector(g))
    return Layout(np.asarray(rows, dtype=np.int64).reshape(-1, len(LAYOUT_COLUMNS)), c0, o)


def gain_array(gains: list[Gains]) -> np.ndarray:
    return np.asarray([v for g in gains for v in gain_vector(g)], dtype=np.float64)


def sensitivity_overrides(N: int) -> np.ndarray:
    """``PH`` that leaves every phi_i as the scenario gives it: rows ``[PH_SCALE, 1, 0, 0]``."""
    ph = np.zeros((N, len(PH_COLUMNS)))
    ph[:, PH_MODE] = PH_SCALE
    ph[:, PH_AMP] = 1.0
    return ph


class System(NamedTuple):
    """What the compiled engine reads of one closed loop (all NumPy arrays; see
    ``rhs_src.py``): a named tuple, so compiled code reads ``S.layout``, not ``S[6]``."""

    psi_ints: np.ndarray  #: psi programs and member index tables (.codegen.PlantTables.it)
    psi_floats: np.ndarray  #: psi parameters
    psi_meta: np.ndarray  #: psi groups (.codegen.META_COLUMNS)
    phi_ints: np.ndarray  #: phi programs and member tables
    phi_floats: np.ndarray  #: phi parameters
    phi_meta: np.ndarray  #: phi groups
    layout: np.ndarray  #: (N, 6) n_i, plant offset, controller start/end, kind, CP offset
    controller_params: np.ndarray  #: CP (module docstring)
    phi_overrides: np.ndarray  #: (N, 4) sensitivity overrides [mode, a, w, p]
    u_max: np.ndarray  #: (N,) actuator limits (inf: none)
    hold: np.ndarray  #: (N + 1,) sampled-data hold: [on, u_1..u_N]
    stack: np.ndarray  #: scratch of the plant evaluator (not shared between runs)
    #: the coloured finite-difference Jacobian of the stiff methods (.sparsity): per column
    #: its rows (CSC pointer and rows), per colour its columns (pointer and columns)
    jac_col_ptr: np.ndarray
    jac_col_rows: np.ndarray
    jac_colour_ptr: np.ndarray
    jac_colour_cols: np.ndarray


def system_tuple(
    psi: PlantTables,
    phi: PlantTables,
    lay: Layout,
    cp: np.ndarray,
    ph: np.ndarray,
    umax: np.ndarray,
    hold: np.ndarray | None = None,
) -> System:
    """The engine's ``S``: plant tables, structure, gains, sensitivity overrides ``ph`` (N, 4),
    actuator limits ``umax`` (N,) and the sampled-data hold ``hold`` (N + 1,; default zeros:
    continuous-time controllers); the Jacobian's pattern and colouring from the psi tables
    and the layout (:func:`.sparsity.jacobian_colouring`)."""
    ph = np.ascontiguousarray(ph, dtype=np.float64).reshape(-1, 4)
    umax = np.ascontiguousarray(umax, dtype=np.float64)
    hold = np.zeros(umax.size + 1) if hold is None else np.ascontiguousarray(hold, np.float64)
    stack = np.empty(max(psi.stack_size, phi.stack_size))
    key = ("jacobian", lay.sysint.tobytes(), lay.n_states)
    jac = psi.memo.get(key)
    if jac is None:  # once per plant and layout (a few per process): the arrays are only read
        if len(psi.memo) > 64:
            psi.memo.clear()
        jac = psi.memo[key] = jacobian_colouring(psi, lay.sysint, lay.n_states)
    return System(
        psi.it,
        psi.ft,
        psi.meta,
        phi.it,
        phi.ft,
        phi.meta,
        lay.sysint,
        cp,
        ph,
        umax,
        hold,
        stack,
        jac.col_ptr,
        jac.col_rows,
        jac.colour_ptr,
        jac.colour_cols,
    )


def tableau(method: str) -> tuple:
    """The compiled stepper's coefficients of ``method``, from its registry ``tableau``: for an
    explicit pair ``(dop, A, B, C, E, E3, E5, P, D, AX, CX, n_stages, error_order)`` read from
    its SciPy ``RungeKutta`` class (``dop``: DOP853's 8th-order error norm and dense output);
    for the stiff steppers their own tuple (see .rosenbrock, .multistep)."""
    m = get_method(method)
    if m.stepper is None:
        raise ValueError(f"{method} has no compiled stepper")
    source = load_object(m.tableau)
    if m.stepper != "rk":  # Rosenbrock-W, LSODA: their own tuple
        return source(method)
    z1, z2 = np.zeros(1), np.zeros((1, 1))
    if hasattr(source, "E3"):  # DOP853: two error estimates, extra dense-output stages
        return (
            True,
            np.ascontiguousarray(source.A),
            source.B.copy(),
            source.C.copy(),
            z1,
            source.E3.copy(),
            source.E5.copy(),
            z2,
            np.ascontiguousarray(source.D),
            np.ascontiguousarray(source.A_EXTRA),
            source.C_EXTRA.copy(),
            int(source.n_stages),
            float(source.error_estimator_order),
        )
    return (
        False,
        np.ascontiguousarray(source.A, dtype=float),
        source.B.astype(float),
        source.C.astype(float),
        source.E.astype(float),
        z1,
        z1,
        np.ascontiguousarray(source.P, dtype=float),
        z2,
        z2,
        z1,
        int(source.n_stages),
        float(source.error_estimator_order),
    )


def tableau_record(method: str) -> tuple:
    """The tableau of ``method`` as its family's named record (:data:`.contract.TABLEAU_RECORDS`:
    the engine's steppers read it by field); the explicit pairs' tuple of :func:`tableau` as an
    :class:`~.contract.RKTableau`."""
    tab = tableau(method)
    return tab if isinstance(tab, TABLEAU_RECORDS) else RKTableau._make(tab)
