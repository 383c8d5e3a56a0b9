"""The engine's contract (sim/_fast/contract.py): written once, emitted, read by name."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from resilient_dsc.control import DominationGains, ProposedGains
from resilient_dsc.realloop.faults import DropoutFault, RampFault, StepFault
from resilient_dsc.sim._fast import contract, modules
from resilient_dsc.sim._fast.health import fault_health
from resilient_dsc.sim._fast.system import COMPILED_METHODS, gain_vector, tableau_record
from resilient_dsc.sim.result import STATUS_MESSAGES

FAST = Path(modules.__file__).parent


def test_contract_needs_no_numba():
    """The contract is plain Python: importable in a process without Numba or NumPy."""
    code = (
        "import sys; sys.modules['numba'] = None; sys.modules['numpy'] = None\n"
        "import importlib.util as u\n"
        f"s = u.spec_from_file_location('c', {str(FAST / 'contract.py')!r})\n"
        "m = u.module_from_spec(s); s.loader.exec_module(m); print(m.C_STATUS)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(contract.C_STATUS)


def test_engine_reads_the_contracts_constants():
    pytest.importorskip("numba")
    mod = modules.engine_module()
    consts = contract.engine_constants()
    assert {"C_STATUS", "L_NJE", "ST_NFEV", "OP_P_MUL_ACC", "FH_KIND", "LY_CP"} <= set(consts)
    assert {k: getattr(mod, k) for k in consts} == consts


def test_constants_unique_where_they_must_be():
    ops = [v for k, v in contract.engine_constants().items() if k.startswith("OP_")]
    assert sorted(ops) == sorted(contract.OPCODES.values()) == list(range(len(ops)))
    slots = [contract.C_JAGE, contract.C_LASTREJ]
    assert min(slots) == contract.CARRY_SIZE and contract.ROS_CARRY_SIZE == max(slots) + 1
    assert contract.LSODA_CARRY_SIZE == contract.CARRY_SIZE + len(contract.LSODA_CARRY_SLOTS)
    assert contract.opcode_constant("stkatan2acc") == "OP_STK_ATAN2_ACC"
    assert contract.opcode_constant("push_t") != contract.opcode_constant("push_T")


def test_status_codes_speak_the_results_vocabulary():
    assert set(contract.STATUS_CODES) == set(range(len(contract.STATUS_NAMES)))
    assert {s for s, _ in contract.STATUS_CODES.values()} <= set(STATUS_MESSAGES)
    assert contract.STATUS_CODES[contract.ST_OK] == ("ok", None)


def test_preludes_declare_the_source_order(monkeypatch):
    assert modules.check_preludes() == []
    text = modules.module_source()
    assert "TYPE_CHECKING" not in text and "noqa: F821" not in text
    assert text.index("def _drive") < text.index("def _rk_step") < text.index("def _ros_step")
    # a source moved before one it names is reported
    order = list(modules.ENGINE_SOURCES)
    k = order.index("loop_src.py")
    order[k], order[k + 1] = order[k + 1], order[k]
    monkeypatch.setattr(modules, "ENGINE_SOURCES", tuple(order))
    assert any("rk_src.py: imports from .loop_src" in p for p in modules.check_preludes())


def test_no_real_call_gets_a_literal_integer():
    """A literal int argument compiles the callee a second time (``Literal[int]``)."""
    assert modules.check_literal_calls() == []
    texts = {
        "a_src.py": "@_jit\ndef f(a, b):\n    return a\n\n\n@_inline\ndef g(a):\n    return a\n",
        "b_src.py": "def h(x):\n    f(x, 0)\n    f(x, np.int64(0))\n    g(1)\n    f(x, -2.0)\n",
    }
    assert modules.check_literal_calls(texts) == [
        "b_src.py:2: f() gets the literal 0 as argument 2"
    ]


def test_engine_sources_pass_the_undefined_name_check():
    sources = sorted(FAST.glob("*_src.py"))
    assert {p.name for p in sources} == set(modules.ENGINE_SOURCES)
    for p in sources:
        assert "noqa: F821" not in p.read_text(), p.name
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(ruff).exists():
        pytest.skip("ruff not installed")
    out = subprocess.run(
        [ruff, "check", "--isolated", "--select", "F821,F401,F811", *map(str, sources)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout


def test_gain_vector_follows_the_cp_fields():
    g = ProposedGains(
        D=3.0,
        b=(3.0, 3.0, 1.0),
        alpha=(5.0, 5.0, 6.0),
        kappa=(0.01, 0.02),
        delta=1.0,
        rho=40.0,
        sigma=1e-4,
        k=(0.0, 0.3, 0.4),
        xhat0=(0.5, 0.6, 0.7),
        Pihat0=0.25,
    )
    cp = gain_vector(g)
    sl = contract.cp_slices(contract.KIND_DSC, 3)
    assert len(cp) == sl["end"].start
    names = [n for n, _ in contract.CP_FIELDS[contract.KIND_DSC]]
    starts = [sl[n].start for n in names] + [sl["end"].start]
    got = {n: cp[a:b] for n, a, b in zip(names, starts, starts[1:], strict=False)}
    assert got["b"] == [3.0, 3.0, 1.0] and got["kappa"] == [0.01, 0.02]
    assert got["kbar"] == list(g.kbar) and got["xhat0"] == [0.5, 0.6, 0.7]
    assert got["D"] == [3.0] and got["rho"] == [40.0] and got["sigma"] == [1e-4]
    assert got["Pihat0"] == [0.25] and got["delta"] == [1.0] and got["alpha"] == [5.0, 5.0, 6.0]
    d = DominationGains(n=2, L=2.0, a=(1.0, 2.0), c=(3.0, 4.0), xhat0=(0.0, 0.1))
    assert gain_vector(d) == [2.0, 1.0, 2.0, 3.0, 4.0, 0.0, 0.1]
    assert len(gain_vector(d)) == contract.cp_slices(contract.KIND_DOMINATION, 2)["end"].start


def test_every_method_has_a_named_tableau_record():
    for method in COMPILED_METHODS:
        tab = tableau_record(method)
        assert isinstance(tab, contract.TABLEAU_RECORDS), method
        assert math.isfinite(getattr(tab, "error_order", 1.0))


FAULTS = [
    StepFault(time=0.1, value=0.5),
    StepFault(time=0.1, value=0.5, width=0.05),
    RampFault(time=0.05, rate=2.0),
    RampFault(time=0.05, rate=2.0, floor=0.6),
    DropoutFault(time=0.05, period=0.1, duration=0.03, floor=0.2),
    DropoutFault(time=0.05, period=0.1, duration=0.03, floor=0.2, width=0.01),
]


def test_fault_health_is_one_function_for_both_loops():
    """The faults' ``health`` and the compiled sampled loop's are the same code, bit for bit."""
    pytest.importorskip("numba")
    from resilient_dsc.sim._fast.jitlaws import fault_health as compiled

    ts = np.concatenate([np.linspace(0.0, 0.6, 1201), [0.05, 0.1, 0.15, 0.08, 0.18]])
    for f in FAULTS:
        row = np.asarray(f.table_row())
        assert row[contract.FH_KIND] == contract.FAULT_CODES[f.kind]
        py = np.array([f.health(float(t)) for t in ts])
        assert np.array_equal(py, [fault_health(row, float(t)) for t in ts])
        assert np.array_equal(py, [compiled(row, float(t)) for t in ts]), f
        assert py.min() < 1.0  # the fault acts on this grid
    assert fault_health(np.zeros(len(contract.FAULT_COLUMNS)), 0.3) == 1.0


@pytest.mark.parametrize("n", [1, 4, 45])
def test_lsoda_work_views_tile_its_carry_exactly(n):
    """Every LSODA array is a view of its own stretch of ``F``, at the documented length,
    and together they cover ``F`` to its last element (run as plain Python: the layout and
    the work are read by name, never by position)."""
    pytest.importorskip("numba")
    mod = modules.engine_module()
    L = mod._ms_layout.py_func(n)
    assert isinstance(L, contract.LsodaLayout)
    lengths = {
        "yh": 13 * n, "P": n * n, "piv": n, "ewt": n, "savf": n, "acor": n,
        "elco": 12 * 13, "tesco": 12 * 3, "el": 13, "cm1": 12, "cm2": 5,
    }  # fmt: skip
    starts = [getattr(L, name) for name in lengths] + [L.size]
    assert starts[0] == 0 and np.diff(starts).tolist() == list(lengths.values())
    scratch = mod._lsoda_scratch_size.py_func(n)  # after the layout (new_carry_lsoda)
    F = np.arange(L.size + scratch, dtype=float)
    W = mod._lsoda_work.py_func(None, n, F, None)
    assert isinstance(W, contract.LsodaWork)
    covered = np.zeros(L.size, dtype=int)
    for name, length in lengths.items():
        view = W.pivf if name == "piv" else getattr(W, name)
        assert view.size == length, name
        assert np.shares_memory(view, F), name
        covered[int(view.flat[0]) : int(view.flat[0]) + length] += 1
    assert (covered == 1).all()  # no gap, no overlap, nothing past the end
    assert W.piv.dtype == np.int64 and W.ys.size == n and W.bad.size == 3
    assert W.y0.size == n and W.pc.size == 13  # scratch, not carried from call to call
    for view in (W.piv, W.ys, W.bad, W.y0, W.pc):  # ... but in F, past its carried part
        assert np.shares_memory(view, F)
        assert view.__array_interface__["data"][0] >= F[L.size :].__array_interface__["data"][0]
    np.testing.assert_array_equal(W.piv, F[L.piv : L.ewt].astype(np.int64))


def test_every_stepper_work_is_a_named_record():
    pytest.importorskip("numba")
    mod = modules.engine_module()
    S = None
    n = 3
    tab = tableau_record("RK45")
    F = np.zeros(n + sum(mod._rk_rows.py_func(tab)) * n)  # the FSAL derivative, then K, Q
    assert isinstance(mod._rk_work.py_func(S, n, F, tab), contract.RKWork)
    tab = tableau_record("ROS34PW2")
    W = mod._ros_work.py_func(
        S, n, np.zeros(2 * n + n * n + mod._ros_scratch_size.py_func(n, tab)), tab
    )
    assert isinstance(W, contract.RosenbrockWork)
    assert W.J.shape == (n, n) and W.f.size == n and W.ft.size == n
    assert W.M.shape == (n, n) and W.piv.dtype == np.int64 and W.U.shape == (tab.m.size, n)


#: the functions called once per RHS, per step or per grid row: compiled without the runtime's
#: reference counting (``_jit_leaf``), which cost as much as their arithmetic
HOT_LEAVES = (
    "psi_all",
    "phi_all",
    "_controllers",
    "_rhs_call",
    "_sample",
    "_rk_step",
    "_ros_step",
    "_fd_jacobian",
    "_lu_solve",
    "_ms_interp",
    "_ms_stoda",
    "_ms_prja",
    "_sampled_row",
    # the step loop of every stepper: its arrays are views of the carry (new_carry*)
    "integrate_carry",
    "integrate_carry_par",
    "rosenbrock_carry",
    "lsoda_carry",
)


def test_the_hot_functions_are_compiled_without_reference_counting():
    pytest.importorskip("numba")
    mod = modules.engine_module()
    counted = [n for n in HOT_LEAVES if getattr(mod, n).targetoptions.get("_nrt", True)]
    assert counted == []
    # the entry points that allocate (the record, the carries) keep the runtime
    for entry in ("new_record", "new_carry", "new_carry_rosenbrock", "new_carry_lsoda"):
        assert getattr(mod, entry).targetoptions.get("_nrt", True), entry


def test_a_leaf_that_allocates_is_refused_at_compile_time():
    numba = pytest.importorskip("numba")
    mod = modules.engine_module()

    def allocates(y):
        z = y.copy()
        return z[0]

    with pytest.raises(numba.core.errors.NumbaError, match="NRT required but not enabled"):
        mod._jit_leaf(allocates)(np.ones(3))


def _extent(a: np.ndarray) -> tuple[int, int]:
    start = a.__array_interface__["data"][0]
    return start, start + a.nbytes


@pytest.mark.parametrize(
    "method, work, carry",
    [
        ("RK45", "_rk_work", "new_carry"),
        ("DOP853", "_rk_work", "new_carry"),
        ("Tsit5", "_rk_work", "new_carry"),
        ("ROS34PW2", "_ros_work", "new_carry_rosenbrock"),
        ("LSODA", "_lsoda_work", "new_carry_lsoda"),
    ],
)
def test_the_carry_holds_every_work_array_whole_and_apart(method, work, carry):
    """The step loop allocates nothing: its arrays and its stepper's are views of ``F``. An
    undersized ``F`` would give shorter views (slices stop at the end; the compiled loop has
    no bounds check), overlapping ones would corrupt each other: both are refused here."""
    pytest.importorskip("numba")
    from resilient_dsc import load_scenario
    from resilient_dsc.sim.compiled import prepare
    from resilient_dsc.sim.simulate import resolve_gains

    mod = modules.engine_module()
    sc = load_scenario("example2")
    prep = prepare(sc.plant, resolve_gains(sc, None))
    tab = tableau_record(method)
    X0 = mod.initial_state(prep.S, prep.x0, 0.0)
    n, N = X0.size, sc.plant.N
    C, Y, F = getattr(mod, carry)(X0, prep.S, tab)
    W = getattr(mod, work).py_func(prep.S, n, F, tab)
    loop = mod._loop_scratch.py_func(F, n, N)
    assert [a.size for a in loop] == [N, N, n, n, n, n]
    views = [a for a in (*W, *loop) if isinstance(a, np.ndarray)]
    for a in views:
        assert a.base is not None and np.shares_memory(a, F)  # a view of the carry
        lo, hi = _extent(a)
        f_lo, f_hi = _extent(F)
        assert f_lo <= lo and hi <= f_hi
    spans = sorted(_extent(a) for a in views)
    for (_, end), (start, _) in zip(spans, spans[1:], strict=False):
        assert end <= start, "two work arrays overlap in the carry"
    # and with what the explicit pairs carry outside W (the FSAL derivative, F[:n]) they fill
    # F exactly: no slot is left over, none is missing
    carried = F[:n].nbytes if work == "_rk_work" else 0
    assert sum(a.nbytes for a in views) + carried == F.nbytes
