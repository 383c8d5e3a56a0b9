"""The closed-loop right-hand side around a Model Exchange plant FMU, compiled by Numba.

One call does what :meth:`resilient_dsc.fmuplant.loop.FmuClosedLoop.rhs` does, in compiled
code: ``fmi2SetTime``, ``fmi2SetContinuousStates`` and ``fmi2GetReal`` (the outputs
``x_{i,1}``), the local controllers (the compiled twins of :mod:`resilient_dsc.control.laws`,
:mod:`resilient_dsc.sim._fast.jitlaws`: the same code as the reference path), then
``fmi2SetReal`` (the inputs) and ``fmi2GetDerivatives``. The FMI functions are called through
ctypes function pointers that Numba freezes into the compiled code as constants, so the
function is compiled once per process and FMU binary (a few seconds) and every instance of
that binary (a run) shares it; ``phi_i(t)`` comes in as a value (the Python of the
sensitivity expressions, evaluated by the caller). The SciPy method classes still drive the
steps (same methods and tolerances as the Python right-hand side, so the two agree to
rounding).

Why not the compiled engine of :mod:`resilient_dsc.sim._fast`: its plant is generated code
from the expression trees; an FMU is a foreign C function. Measured (docs/fmu-plant.md): this
right-hand side costs a few microseconds per call instead of ~60 us of FMI calls through
Python plus the Python controllers, which brings a whole run within a small factor of the
native compiled run.
"""

from __future__ import annotations

import ctypes
from ctypes import c_void_p

import numpy as np

from ..control.gains import DominationGains, ProposedGains

#: kind codes of the packed controller table
PROPOSED, DOMINATION = 0, 1
CALLS = {1: "fmi2SetTime", 2: "fmi2SetContinuousStates", 3: "fmi2GetReal", 4: "fmi2SetReal"}
CALLS[5] = "fmi2GetDerivatives"


def controller_tables(controllers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(kinds, n, P)``: the controllers' laws as the packed rows ``core`` reads
    (proposed: D, delta, rho, sigma, b, alpha, kappa, kbar; domination: L, a, c)."""
    N = len(controllers)
    kinds = np.empty(N, np.int64)
    ns = np.empty(N, np.int64)
    rows = []
    for i, c in enumerate(controllers):
        g = c.gains
        ns[i] = g.n
        if isinstance(g, ProposedGains):
            n, D, b, alpha, kappa, delta, rho, sigma, kbar = c.law_arrays
            kinds[i] = PROPOSED
            rows.append([D, delta, rho, sigma, *b, *alpha, *kappa, *kbar])
        elif isinstance(g, DominationGains):
            n, L, a, cc = c.law_arrays
            kinds[i] = DOMINATION
            rows.append([L, *a, *cc])
        else:  # pragma: no cover - Gains is a closed union
            raise TypeError(type(g).__name__)
    width = max(len(r) for r in rows)
    P = np.zeros((N, width))
    for i, r in enumerate(rows):
        P[i, : len(r)] = r
    return kinds, ns, P


# ----------------------------------------------------------------------------- whole run
#: SciPy's RK45 (Dormand-Prince 5(4)): tableau, error estimate and dense output, as
#: scipy.integrate._ivp.rk.RK45 (same step control: SAFETY, MIN_FACTOR, MAX_FACTOR)
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_A = np.array(
    [
        [0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ]
)
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_P = np.array(
    [
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [
            0,
            127303824393 / 49829197408,
            -318862633887 / 49829197408,
            701980252875 / 199316789632,
        ],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ]
)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
#: status codes of :func:`run_compiled`
OK, DIVERGED, NONFINITE, FAILED, BUDGET, FMI = 0, 1, 2, 3, 4, 5
_runner = None
#: signatures of the FMI 2.0 functions the run calls, pointers and sizes as intp (x86-64 and
#: arm64 pass both in one 64-bit register): Numba first-class function types, whose key is the
#: signature alone, so the compiled run is cached on disk for every FMU
_SIGS = {
    "fmi2SetTime": ("int32", ("intp", "float64")),
    "fmi2SetContinuousStates": ("int32", ("intp", "uintp", "intp")),
    "fmi2GetReal": ("int32", ("intp", "uintp", "intp", "uintp")),
    "fmi2SetReal": ("int32", ("intp", "uintp", "intp", "uintp")),
    "fmi2GetDerivatives": ("int32", ("intp", "uintp", "intp")),
}


def _signature(ret, args):
    from numba import types

    return getattr(types, ret)(*(getattr(types, a) for a in args))


_CFunction = None


def _function(address: int, ret: str, args: tuple[str, ...]):
    """A C function at ``address`` as a Numba first-class function value."""
    global _CFunction
    if _CFunction is None:
        import numba.experimental.function_type  # noqa: F401 - registers the protocol's typeof
        from numba import types

        class CFunction(types.WrapperAddressProtocol):
            """A C function pointer with its Numba signature."""

            def __init__(self, address: int, sig):
                self._address, self._sig = int(address), sig

            def __wrapper_address__(self) -> int:
                return self._address

            def signature(self):
                return self._sig

        _CFunction = CFunction
    return _CFunction(address, _signature(ret, args))


def _make_runner():
    """``(run, record)`` of the generated module (see :mod:`._fmu_jit`'s docstring)."""
    import hashlib
    from pathlib import Path

    import numba

    from ..control import laws
    from ._fast.modules import load_module

    here = Path(__file__).parent
    deps = Path(laws.__file__).read_text() + (here / "_fast" / "jitlaws.py").read_text()
    key = hashlib.sha256(deps.encode()).hexdigest()[:16]
    text = (here / "_fmu_jit.py").read_text()
    mod = load_module(f"# key: numba {numba.__version__}, laws.py + jitlaws.py {key}\n{text}")
    return mod.run, mod.record


_phi_cache: dict[str, object] = {}


def _numbers_as_slots(e, consts: list[float], N: int):
    """``e`` with every number (but a power's exponent, which ``emit`` special-cases) replaced
    by the slot ``v[N + k]``, its value appended to ``consts``: one compiled function per
    expression shape, whatever its numbers (a sweep's or a tuning study's phi_i)."""
    from ..expr import Binary, Call, Num, Unary, Var

    if isinstance(e, Num):
        consts.append(float(e.value))
        return Var(f"_c{N + len(consts) - 1}")
    if isinstance(e, Unary):
        return Unary(e.op, _numbers_as_slots(e.operand, consts, N))
    if isinstance(e, Binary):
        left = _numbers_as_slots(e.left, consts, N)
        right = e.right if e.op == "**" and isinstance(e.right, Num) else None
        if right is None:
            right = _numbers_as_slots(e.right, consts, N)
        return Binary(e.op, left, right)
    if isinstance(e, Call):
        return Call(e.func, tuple(_numbers_as_slots(a, consts, N) for a in e.args))
    return e


def phi_pointer(exprs):
    """``(fn, consts)``: a C function ``phi(t, v)`` writing phi_i(t) into ``v[:N]`` from the
    numbers in ``v[N:]`` = ``consts`` (a Numba ``cfunc`` of the emitted expressions, compiled
    once per expression shape and process)."""
    import math

    import numba

    from ..expr import emit

    N = len(exprs)
    consts: list[float] = []
    shaped = [_numbers_as_slots(e, consts, N) for e in exprs]
    slots = {"t": "t", **{f"_c{N + k}": f"v[{N + k}]" for k in range(len(consts))}}
    body = [f"    v[{i}] = {emit(e, slots)}" for i, e in enumerate(shaped)]
    key = "\n".join(body)
    values = np.asarray(consts, float)
    hit = _phi_cache.get(key)
    if hit is not None:
        return hit[1], values

    def _sign(v):  # pragma: no cover - compiled
        return 1.0 if v > 0 else -1.0 if v < 0 else 0.0

    def _pow(a, b):  # pragma: no cover - compiled (IEEE: NaN/inf instead of raising)
        return math.pow(a, b)

    env = {
        "math": math,
        "numba": numba,
        "np": np,
        "_sign": numba.njit(_sign),
        "_pow": numba.njit(error_model="numpy")(_pow),
    }
    src = f"def phi_c(t, p):\n    v = numba.carray(p, {N + len(consts)}, dtype=np.float64)\n{key}\n"
    # generated from the validated trees by ``emit`` (numbers, t, operators, whitelisted calls)
    exec(compile(src, "<resilient_dsc.fmu_phi_c>", "exec"), env)  # noqa: S102
    cf = numba.cfunc(numba.types.void(numba.types.float64, numba.types.voidptr))(env["phi_c"])
    fn = _function(cf.address, "void", ("float64", "uintp"))
    _phi_cache[key] = (cf, fn)  # the cfunc stays alive with its function value
    return fn, values


def run_compiled(loop, exprs, t_grid, opts):
    """The whole run of ``loop`` (an FMU closed loop without sensor faults) in compiled code:
    SciPy's RK45 ported (same step control), the controllers and the FMI calls all inside one
    Numba call; returns ``(status, detail, nfev, steps, t, X, t_last, y_last)``."""
    global _runner
    if _runner is None:
        _runner = _make_runner()
    run, record = _runner
    fmu = loop.fmu
    dll = fmu._fmu.dll
    fns = tuple(
        _function(ctypes.cast(getattr(dll, name), c_void_p).value, *_SIGS[name])
        for name in ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetReal")
        + ("fmi2SetReal", "fmi2GetDerivatives")
    )
    kinds, ns, P = controller_tables(loop.controllers)
    offs = np.asarray(loop.ctrl_offsets, np.int64)
    umax = np.array([np.inf if m is None else float(m) for m in loop._umax])
    X0 = loop.initial_state(float(t_grid[0]))
    phi, consts = phi_pointer(exprs)
    ovr = np.asarray(fmu.spec.output_vrs, np.uint32)
    uvr = np.asarray(fmu.spec.input_vrs, np.uint32)
    tables = (fmu.nx, kinds, ns, offs, P, ovr, uvr, umax)
    status, detail, nfev, steps, filled, out, t_last, y_last = run(
        *fns,
        phi,
        fmu._component,
        X0,
        np.asarray(t_grid, float),
        float(opts.rtol),
        float(opts.atol),
        float(opts.max_step),
        float(opts.divergence_bound),
        int(opts.max_nfev or 0),
        *tables,
        consts,
    )
    fmu.time = float(t_last)

    def signals(t, X):
        """``{"u", "y", "phi", "x1"}`` rows at times ``t`` and states ``X`` (NaN where the
        FMU cannot evaluate a row)."""
        U, Y, PH, O = record(*fns, phi, fmu._component, np.asarray(t, float), X, *tables, consts)
        return {"u": U, "ucmd": U, "y": Y, "phi": PH, "x1": O}

    return (
        status,
        detail,
        nfev,
        steps,
        t_grid[:filled],
        out[:filled],
        float(t_last),
        y_last,
        signals,
    )
