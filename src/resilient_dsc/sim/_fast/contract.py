"""The engine's contract, written once: every layout both sides of the Python/compiled line read.

Plain Python (no Numba, no NumPy): :mod:`.modules` emits :func:`engine_constants` as literal
assignments into the header of the engine module, so the compiled sources read ``C[C_STATUS]``,
``op == OP_P_MUL_ACC``, ``FH[i, FH_KIND]``; the Python callers import the same names from here
(``C[C_STATUS]``, :data:`STATUS_CODES`, :class:`RKTableau` fields). A slot, code or field is
added here and nowhere else.

* the *carry* ``C`` (float vector) of a run split into calls: the driver's slots ``C_*`` (every
  method), then the Rosenbrock method's, then LSODA's ``L_*``;
* the *status codes* ``ST_*`` and their meaning (:data:`STATUS_CODES`);
* the *fault table* ``FH`` (N, 6) of the sampled-data loop and its fault codes;
* the *opcodes* of the plant programs (:data:`OPCODES`, ``OP_*``) and the columns of a
  program table's ``meta`` (``META_*``);
* the *closed-loop layout* ``S.layout`` (N, 6) columns (``LY_*``) and the controller-parameter
  vector ``CP`` of each controller kind (``CP_*``);
* the *tableau records* of each method family (:class:`RKTableau`, :class:`RosenbrockTableau`,
  :class:`MultistepTableau`): named tuples, read by field in compiled code (``tab.n_stages``);
* the output *record* ``rec`` of a run, the per-subsystem *metrics* columns and the per-run
  *batch info* columns.
"""

from __future__ import annotations

from typing import Any, NamedTuple

# ----------------------------------------------------------------------------- the carry
#: the driver's carry slots (every method): time reached, step size, counters, grid rows
#: filled, status, the failure (state index, time, value), started flag, rows of the record
CARRY_SLOTS = (
    "t",
    "h_abs",
    "nfev",
    "steps",
    "rejected",
    "filled",
    "status",
    "fail_index",
    "fail_time",
    "fail_value",
    "started",
    "rows",
)
(
    C_T,
    C_H,
    C_NFEV,
    C_STEPS,
    C_REJ,
    C_FILLED,
    C_STATUS,
    C_FIDX,
    C_FTIME,
    C_FVAL,
    C_STARTED,
    C_ROWS,
) = range(len(CARRY_SLOTS))
CARRY_SIZE = len(CARRY_SLOTS)

#: ROS34PW2's own slots after the driver's: the Jacobian's age (-1: rebuild), last step rejected
ROS_CARRY_SLOTS = ("jac_age", "last_rejected")
C_JAGE, C_LASTREJ = range(CARRY_SIZE, CARRY_SIZE + len(ROS_CARRY_SLOTS))
ROS_CARRY_SIZE = CARRY_SIZE + len(ROS_CARRY_SLOTS)

#: LSODA's scalars after the driver's slots (the names of ODEPACK's ``stoda``/``lsoda``)
LSODA_CARRY_SLOTS = (
    "CONIT",
    "CRATE",
    "HOLD",
    "RMAX",
    "EL0",
    "H",
    "HMXI",
    "HU",
    "RC",
    "TN",
    "TSW",
    "PDEST",
    "PDLAST",
    "PDNORM",
    "IALTH",
    "IPUP",
    "LMAX",
    "NSLP",
    "JSTART",
    "L",
    "METH",
    "MITER",
    "MAXORD",
    "NQ",
    "NST",
    "NJE",
    "NQU",
    "ICOUNT",
    "IRFLAG",
    "MUSED",
    "TREP",
    "NSWITCH",
)
_LSODA_SLOT = {f"L_{name}": CARRY_SIZE + k for k, name in enumerate(LSODA_CARRY_SLOTS)}
L_NJE = _LSODA_SLOT["L_NJE"]  #: Jacobians evaluated (``result.stats["jacobians"]``)
L_NSWITCH = _LSODA_SLOT["L_NSWITCH"]  #: switches Adams <-> BDF (``result.stats["switches"]``)
LSODA_CARRY_SIZE = CARRY_SIZE + len(LSODA_CARRY_SLOTS)

# ----------------------------------------------------------------------------- status codes
#: code -> name (``ST_<NAME>`` in the engine)
STATUS_NAMES = (
    "OK",
    "DIVERGED",
    "NONFINITE",
    "SMALL_STEP",
    "NFEV",
    "NONFINITE_STATE",
    "ERRTEST",
    "CONVERGENCE",
    "TOO_ACCURATE",
)
(
    ST_OK,
    ST_DIVERGED,
    ST_NONFINITE,
    ST_SMALL_STEP,
    ST_NFEV,
    ST_NONFINITE_STATE,
    ST_ERRTEST,
    ST_CONVERGENCE,
    ST_TOO_ACCURATE,
) = range(len(STATUS_NAMES))

#: status code -> (status of :data:`~resilient_dsc.sim.result.STATUS_MESSAGES`, cause or None:
#: the caller words it, :func:`~resilient_dsc.sim.compiled.failure_dict`)
STATUS_CODES: dict[int, tuple[str, str | None]] = {
    ST_OK: ("ok", None),
    ST_DIVERGED: ("diverged", None),
    ST_NONFINITE: ("nonfinite", "the derivative became NaN or infinite"),
    ST_SMALL_STEP: ("failed", "Required step size is less than spacing between numbers."),
    ST_NFEV: ("failed", None),
    ST_NONFINITE_STATE: ("nonfinite", None),
    ST_ERRTEST: ("failed", "repeated error test failures (LSODA)"),
    ST_CONVERGENCE: ("failed", "repeated corrector convergence failures (LSODA)"),
    ST_TOO_ACCURATE: ("failed", "too much accuracy requested for the machine precision (LSODA)"),
}
#: codes of a state beyond the divergence bound (finite, non-finite)
ST_BOUND = (ST_DIVERGED, ST_NONFINITE_STATE)

# ----------------------------------------------------------------------------- fault table
#: columns of a row of the fault table ``FH`` (N, 6) of the sampled-data loop
FAULT_COLUMNS = ("kind", "time", "p1", "p2", "p3", "p4")
FH_KIND, FH_TIME, FH_P1, FH_P2, FH_P3, FH_P4 = range(len(FAULT_COLUMNS))
#: fault kind -> code in column ``kind`` (0: no fault), and what ``p1..p4`` hold
FAULT_NONE, FAULT_STEP, FAULT_RAMP, FAULT_DROPOUT = 0.0, 1.0, 2.0, 3.0
FAULT_CODES: dict[str, float] = {"step": FAULT_STEP, "ramp": FAULT_RAMP, "dropout": FAULT_DROPOUT}
FAULT_PARAMS: dict[str, tuple[str, ...]] = {
    "step": ("value", "width"),
    "ramp": ("rate", "floor"),  # floor NaN: none
    "dropout": ("period", "duration", "floor", "width"),
}

# ----------------------------------------------------------------------------- plant programs
_LEAVES = ("P", "X", "R")  #: operand kinds of the fused operators: parameter, state, register
_ARITH = ("+", "-", "*", "/")


def _opcode_names() -> list[str]:
    names = ["push_P", "push_X", "push_R", "push_t", "push_u", "store", "push_T"]
    names += [f"acc{b}{k}" for k in _LEAVES for b in _ARITH]  # acc = acc op leaf
    names += [f"{k}{b}acc" for k in _LEAVES for b in _ARITH]  # acc = leaf op acc
    names += [f"stk{b}acc" for b in (*_ARITH, "pow", "atan2", "min", "max")]
    names += ["sqr", "cube", "quart", "neg", "sin", "cos", "tan", "exp", "log", "sqrt"]
    names += ["abs", "tanh", "sinh", "cosh", "atan", "sign"]
    return names


#: opcodes of an executable program of the accumulator machine (:mod:`.codegen` writes them,
#: ``plant_eval_src.py`` runs them): ``acc`` holds the value on top, ``push_*`` moves ``acc``
#: onto the member's stack and loads a leaf (a parameter ``P``, a state slot ``X`` of the
#: member's index row, a register ``R`` holding a common sub-expression, ``t``, the own input
#: ``u``); ``acc+P`` is ``acc = acc + parameter``, ``P-acc`` is ``acc = parameter - acc``,
#: ``stk*acc`` pops the left operand; ``store`` copies ``acc`` into a register; ``push_T``
#: pushes the sine or cosine of a state from the plant's *trig table*; the functions and
#: powers act on ``acc``.
OPCODES: dict[str, int] = {name: code for code, name in enumerate(_opcode_names())}

_PUSH_WORDS = {"push_t": "OP_PUSH_TIME", "push_T": "OP_PUSH_TRIG", "push_u": "OP_PUSH_INPUT"}
_SYMBOLS = {"+": "_ADD_", "-": "_SUB_", "*": "_MUL_", "/": "_DIV_"}


def opcode_constant(name: str) -> str:
    """The engine's name of opcode ``name``: ``P*acc`` -> ``OP_P_MUL_ACC``, ``stkpowacc`` ->
    ``OP_STK_POW_ACC``, ``push_P`` -> ``OP_PUSH_P``, ``sin`` -> ``OP_SIN`` (``push_t``, ``push_T``:
    ``OP_PUSH_TIME``, ``OP_PUSH_TRIG``)."""
    if name in _PUSH_WORDS:
        return _PUSH_WORDS[name]
    for sym, word in _SYMBOLS.items():
        name = name.replace(sym, word)
    if name.startswith("stk") and name.endswith("acc") and "_" not in name:
        name = f"stk_{name[3:-3]}_acc"  # stkpowacc, stkatan2acc, stkminacc, stkmaxacc
    return "OP_" + name.upper()


#: columns of a program table's ``meta`` (one row per group): members, member-table offset
#: and stride in ``it``, parameter offset and count in ``ft``, program offset and length
#: (pairs) in ``it``, slots per member, kind (:data:`META_KIND_PROGRAM`, or the sines /
#: cosines of the trig table: rows ``place, state``) and the state slots of a member row
#: (``out, sub, states..., trig places...``; read by the Jacobian's pattern, not the evaluator)
META_COLUMNS = (
    "members",
    "io",
    "stride",
    "fo",
    "n_params",
    "po",
    "n_ops",
    "depth",
    "kind",
    "n_states",
)
(
    META_MEMBERS,
    META_IO,
    META_STRIDE,
    META_FO,
    META_NPARAMS,
    META_PO,
    META_NOPS,
    META_DEPTH,
    META_KIND,
    META_NSTATES,
) = range(len(META_COLUMNS))
META_KIND_PROGRAM, META_KIND_SIN, META_KIND_COS = 0, 1, 2
#: a member row of a program group: its output index, its subsystem, then its state slots
ROW_OUT, ROW_SUB, ROW_STATES = 0, 1, 2
#: a row of the trig table (kinds sin, cos): its place in the table, the state
TRIG_PLACE, TRIG_STATE = 0, 1

# ----------------------------------------------------------------------------- the closed loop
#: columns of ``S.layout`` (N, 6), one row per subsystem: order n_i, offset of x_{i,1} in X,
#: controller state start / end in X, controller kind, offset of its parameters in ``CP``
LAYOUT_COLUMNS = ("n", "plant", "ctrl_start", "ctrl_end", "kind", "cp")
LY_N, LY_PLANT, LY_CSTART, LY_CEND, LY_KIND, LY_CP = range(len(LAYOUT_COLUMNS))
KIND_DSC, KIND_DOMINATION = 0, 1  #: controller kinds (column ``kind``)

#: the parameters of one controller in ``CP`` from its offset, as ``(name, length)`` with the
#: length a multiple of n (``(a, b)``: ``a n + b``): proposed / nonadaptive (kind 0), length
#: ``4 + 5n`` (``rho = Pihat0 = 0`` for nonadaptive) and domination (kind 1), length ``1 + 3n``
CP_FIELDS: dict[int, tuple[tuple[str, tuple[int, int]], ...]] = {
    KIND_DSC: (
        ("D", (0, 1)),
        ("delta", (0, 1)),
        ("rho", (0, 1)),
        ("sigma", (0, 1)),
        ("Pihat0", (0, 1)),
        ("b", (1, 0)),
        ("alpha", (1, 0)),
        ("kappa", (1, -1)),
        ("kbar", (1, 0)),
        ("xhat0", (1, 0)),
    ),
    KIND_DOMINATION: (("L", (0, 1)), ("a", (1, 0)), ("c", (1, 0)), ("xhat0", (1, 0))),
}


def _cp_starts(kind: int) -> dict[str, tuple[int, int]]:
    """Start of each field as ``(a, b)`` = ``a n + b``."""
    out, a, b = {}, 0, 0
    for name, (da, db) in CP_FIELDS[kind]:
        out[name] = (a, b)
        a, b = a + da, b + db
    out["end"] = (a, b)
    return out


def cp_slices(kind: int, n: int) -> dict[str, slice]:
    """Where each parameter of a controller of ``kind`` and order ``n`` sits in its ``CP``
    slice (``"end"``: its length)."""
    return {k: slice(a * n + b, None) for k, (a, b) in _cp_starts(kind).items()}


# ----------------------------------------------------------------------------- tableaux


class RKTableau(NamedTuple):
    """An explicit Runge-Kutta pair (SciPy's ``RungeKutta`` attributes; ``dop``: DOP853's
    combined error estimate and its extra dense-output stages ``AX``/``CX``)."""

    dop: bool
    A: Any  #: (s, s) stage coefficients
    B: Any  #: (s,) weights
    C: Any  #: (s,) stage times
    E: Any  #: (s + 1,) error estimator (DOP853: unused)
    E3: Any  #: DOP853's 3rd-order estimator (else unused)
    E5: Any  #: DOP853's 5th-order estimator (else unused)
    P: Any  #: (s + 1, k) dense-output polynomial (DOP853: unused)
    D: Any  #: DOP853's dense-output coefficients (else unused)
    AX: Any  #: DOP853's extra stages' coefficients (else unused)
    CX: Any  #: DOP853's extra stages' times (else unused)
    n_stages: int
    error_order: float


class RosenbrockTableau(NamedTuple):
    """A Rosenbrock-W method in the transformed form (see :mod:`.rosenbrock`)."""

    A: Any  #: (s, s) ``alpha Gamma^-1``
    CM: Any  #: (s, s) ``diag(1/gamma) - Gamma^-1``
    m: Any  #: (s,) ``b Gamma^-1``
    me: Any  #: (s,) ``(b - bhat) Gamma^-1``
    a: Any  #: (s,) stage times
    g: Any  #: (s,) the df/dt terms
    gamma: float
    error_order: float
    jac_age: int  #: accepted steps between two Jacobians


class MultistepTableau(NamedTuple):
    """LSODA's constants (the rest is built in ``cfode``)."""

    sm1: Any  #: (12,) the Adams stability bounds of orders 1..12


#: the record types the engine's steppers read (one per method family)
TABLEAU_RECORDS = (RKTableau, RosenbrockTableau, MultistepTableau)


# ----------------------------------------------------------------------- stepper work
# What a stepper's ``_<prefix>_work`` returns (``W``, built once per call of the step loop,
# read by name by its other six functions): views of the carry ``F`` and scratch arrays.
class RKWork(NamedTuple):
    """The explicit pairs' work (``_rk_work``): views of ``F``'s scratch after the FSAL
    derivative (recomputed on every step: nothing of it is carried from call to call)."""

    K: Any  #: (stages + 1 + extra, n) the stages (DOP853: and its dense-output stages)
    Q: Any  #: (rows, n) the dense-output coefficients of the last step


class RosenbrockWork(NamedTuple):
    """ROS34PW2's work (``_ros_work``), all views of ``F = [f (n), J (n n, row-major), df/dt
    (n) | M, piv, U, K, fnew | the loop's scratch]`` (the first three carried)."""

    f: Any  #: (n,) f(t, y) at the current point (a view of ``F``)
    J: Any  #: (n, n) the Jacobian approximation W of the W-method (a view of ``F``)
    ft: Any  #: (n,) df/dt (a view of ``F``)
    M: Any  #: (n, n) the LU of I / (h gamma) - J
    piv: Any  #: (n,) its pivots
    U: Any  #: (stages, n) the stage increments
    K: Any  #: (n,) a stage's right-hand side
    fnew: Any  #: (n,) f at the new point


class LsodaLayout(NamedTuple):
    """Where LSODA's arrays start in its carry ``F`` (``_ms_layout(n)``), and ``F``'s size."""

    yh: int  #: the Nordsieck history (13 n, 13 rows of n)
    P: int  #: the LU of P = I - h el0 J (n n)
    piv: int  #: its pivots, as floats (n)
    ewt: int  #: the inverse error weights (n)
    savf: int  #: f at the predicted point (n)
    acor: int  #: the accumulated correction (n)
    elco: int  #: the method coefficients (12 x 13)
    tesco: int  #: the test constants (12 x 3)
    el: int  #: the current order's coefficients (13)
    cm1: int  #: the Adams stability constants (12)
    cm2: int  #: the BDF ones (5)
    size: int  #: the length of ``F``


class LsodaWork(NamedTuple):
    """LSODA's work (``_lsoda_work``): views of ``F`` at :class:`LsodaLayout`, and of its
    scratch after it (``new_carry_lsoda``)."""

    yh: Any  #: (13, n)
    P: Any  #: (n, n)
    pivf: Any  #: (n,) the pivots as kept in ``F``
    piv: Any  #: (n,) the pivots as integers (written back to ``pivf`` at the end)
    ewt: Any
    savf: Any
    acor: Any
    elco: Any  #: (12, 13)
    tesco: Any  #: (12, 3)
    el: Any  #: (13,)
    cm1: Any  #: (12,)
    cm2: Any  #: (5,)
    ys: Any  #: (n,) the corrector's iterate (stoda's y)
    bad: Any  #: (3,) a non-finite derivative: index, time, value
    y0: Any  #: (n,) the difference Jacobian's unperturbed point (prja's scratch)
    pc: Any  #: (13,) the polynomial coefficients of cfode (its scratch)


# ----------------------------------------------------------------------------- outputs
class Record(NamedTuple):
    """The output record ``rec`` of one run (``new_record``; rows past ``C[C_ROWS]`` unused):
    ``G + 1`` rows (the grid and a spare row for the failure state)."""

    T: Any  #: (G + 1,) times
    Xs: Any  #: (G + 1, store_idx.size) the stored states
    U: Any  #: (G + 1, u_idx.size) u_i as applied to the plant
    Yo: Any  #: (G + 1, y_idx.size) y_i = phi_i x_{i,1}
    PHo: Any  #: (G + 1, phi_idx.size) phi_i
    store_idx: Any  #: the closed-loop states stored
    u_idx: Any  #: the subsystems whose u_i, y_i, phi_i are stored
    y_idx: Any
    phi_idx: Any
    M: Any  #: (RUNNING_SIZE, N) the running metrics (rows ``M_*``)
    RB: Any  #: (R, N) ring buffer of |x_{i,1}| over the last R rows (R = 0: no metrics)


#: rows of the running metrics ``Record.M``: last row outside the band, iae, max |u_i|,
#: previous |x_{i,1}|
RUNNING_ROWS = ("last_outside", "iae", "max_abs_u", "previous")
M_LAST_OUT, M_IAE, M_MAX_U, M_PREV = range(len(RUNNING_ROWS))
RUNNING_SIZE = len(RUNNING_ROWS)
#: columns of the per-subsystem metrics ``out[i]`` of ``finish_metrics`` (NaN for "None")
METRIC_COLUMNS = ("ultimate_bound", "settling_time", "iae_x1", "max_abs_u", "final_Pihat")
MET_UB, MET_SETTLING, MET_IAE, MET_MAX_U, MET_PIHAT = range(len(METRIC_COLUMNS))
METRICS_SIZE = len(METRIC_COLUMNS)
#: columns of the per-run ``info`` (R, 7) of a compiled batch (``sim.compiled.run_batch``)
BATCH_INFO = ("status", "fail_index", "fail_time", "fail_value", "nfev", "steps", "rejected")
(
    BI_STATUS,
    BI_FIDX,
    BI_FTIME,
    BI_FVAL,
    BI_NFEV,
    BI_STEPS,
    BI_REJ,
) = range(len(BATCH_INFO))


class SampledRows(NamedTuple):
    """The rows of a sampled-data run (``sampled_run``): G + 1 rows, filled to ``C[C_ROWS]``."""

    T: Any  #: (G + 1,) times
    X: Any  #: (G + 1, n) the full closed-loop state
    U: Any  #: (G + 1, N) u_i applied (held, saturated)
    UCMD: Any  #: (G + 1, N) u_i commanded
    YMEAS: Any  #: (G + 1, N) the measured y_i (faults, noise, quantisation)
    PHI: Any  #: (G + 1, N) phi_i(t) = h_i(t) phi0_i(t)
    Y: Any  #: (G + 1, N) y_i = phi_i x_{i,1}


#: columns of a row ``[mode, a, w, p]`` of the sensitivity overrides ``S.phi_overrides``
#: (N, 4) and its modes: ``PH_SCALE`` phi_i -> 1 + a (phi_i - 1); ``PH_SINE`` phi_i ->
#: 1 + a sin(w t + p)
PH_COLUMNS = ("mode", "a", "w", "p")
PH_MODE, PH_AMP, PH_FREQ, PH_PHASE = range(len(PH_COLUMNS))
PH_SCALE, PH_SINE = 0.0, 1.0
#: the sampled-data hold ``S.hold`` (N + 1,): ``[on, u_1..u_N]``
HOLD_ON, HOLD_U = 0, 1


BATCH_INFO_SIZE = len(BATCH_INFO)

# the generated names: LSODA's slots ``L_*``, the opcodes ``OP_*`` and the controller
# parameters ``CP_<KIND>_<FIELD>_N`` / ``_C`` (the field starts at ``o + N n + C``, ``o`` the
# controller's offset in ``CP``)
globals().update(_LSODA_SLOT)
_OP_NAMES = {opcode_constant(name): code for name, code in OPCODES.items()}
if len(_OP_NAMES) != len(OPCODES):  # pragma: no cover - a new opcode whose name collides
    raise RuntimeError("two opcodes share an engine name (contract.opcode_constant)")
globals().update(_OP_NAMES)
for _kind, _prefix in {KIND_DSC: "CP_DSC", KIND_DOMINATION: "CP_DOM"}.items():
    for _field, (_a, _b) in _cp_starts(_kind).items():
        globals()[f"{_prefix}_{_field.upper()}_N"] = _a
        globals()[f"{_prefix}_{_field.upper()}_C"] = _b

#: prefixes of the constants emitted into the engine (with the ``*_SIZE`` names)
_EMITTED = ("C_", "L_", "ST_", "FH_", "FAULT_", "OP_", "META_", "ROW_", "TRIG_", "LY_", "KIND_")
_EMITTED += ("CP_",)
_EMITTED += ("M_", "MET_", "BI_", "PH_", "HOLD_")


def batch_info_row(C, row) -> None:
    """Write the outcome and counters of a run's carry ``C`` into its ``info`` row (``BI_*``)."""
    row[BI_STATUS], row[BI_FIDX], row[BI_FTIME], row[BI_FVAL] = (
        C[C_STATUS],
        C[C_FIDX],
        C[C_FTIME],
        C[C_FVAL],
    )
    row[BI_NFEV], row[BI_STEPS], row[BI_REJ] = C[C_NFEV], C[C_STEPS], C[C_REJ]


def carry_counters(C) -> dict[str, int]:
    """``nfev``, ``steps``, ``rejected`` of a carry ``C`` (``result.stats``)."""
    return {"nfev": int(C[C_NFEV]), "steps": int(C[C_STEPS]), "rejected": int(C[C_REJ])}


def engine_constants() -> dict[str, int | float]:
    """Every constant the engine's compiled sources read, by name, in definition order."""
    out: dict[str, int | float] = {}
    for name, value in globals().items():
        if type(value) not in (int, float) or name.startswith("_"):
            continue
        if name.startswith(_EMITTED) or name.endswith("_SIZE"):
            out[name] = value
    return out


def engine_header() -> str:
    """The constants as assignments of the engine module's header (see :mod:`.modules`)."""
    lines = ["# the engine's contract (emitted from resilient_dsc.sim._fast.contract)"]
    lines += [f"{name} = {value!r}" for name, value in engine_constants().items()]
    return "\n".join(lines) + "\n"
