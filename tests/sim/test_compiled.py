"""Compiled path (sim/compiled.py) against the SciPy reference path.

Agreement contract: Example 2 and random smooth scenarios within 1e-6 on every signal
at the default tolerances; Example 1 from t = 5 s within 1e-3 on the states and 1% on Pihat
(slow at the default tolerances; at RK45 rtol 1e-6 in the default suite). The compiled code is
cached on disk (``$RESILIENT_DSC_CACHE``), so only the first run on a machine compiles.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from resilient_dsc import simulate
from resilient_dsc.control import DominationGains
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.scenarios.registry import SHIPPED
from resilient_dsc.sim import engine_cache_dir as cache_dir
from resilient_dsc.sim._fast import codegen
from resilient_dsc.sim._fast.modules import module_source
from resilient_dsc.sim.simulate import resolve_gains

SIGNAL_TOL = 1e-6


def max_diff(a, b) -> float:
    assert a.names == b.names
    assert np.array_equal(a.t, b.t)
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in a.names)


def max_scaled_diff(a, b) -> float:
    """Largest deviation of each signal over ``atol + rtol |b|`` with atol = rtol = 1
    (as scipy's test_ivp scales errors): random plants reach |u| ~ 1e4, where an absolute
    1e-6 is below the integrators' own rtol of 1e-11 times the accumulated steps."""
    assert a.names == b.names
    return max(float(np.max(np.abs(a[n] - b[n]) / (1.0 + np.max(np.abs(b[n]))))) for n in a.names)


def with_domination(scenario, L=3.0):
    return scenario.with_gains([DominationGains(n=n, L=L) for n in scenario.orders])


@pytest.fixture(scope="module")
def example2():
    return load_scenario("example2")


def test_example2_proposed_agrees_at_default_tolerances(example2):
    ref = simulate(example2, backend="reference")
    fast = simulate(example2, backend="compiled")
    assert fast.status == ref.status == "ok"
    assert max_diff(fast, ref) < SIGNAL_TOL
    # same algorithm, same step sequence
    assert fast.stats["nfev"] == ref.stats["nfev"]
    assert fast.stats["steps"] == ref.stats["steps"]
    assert fast.stats["backend"] == "compiled"
    assert fast.stats["wall_s"] > 0


@pytest.mark.parametrize("controller", ["nonadaptive", "domination"])
def test_example2_other_controllers_agree(example2, controller):
    sc = with_domination(example2) if controller == "domination" else example2
    kw = {} if controller == "domination" else {"controller": controller}
    ref = simulate(sc, backend="reference", horizon=5.0, **kw)
    fast = simulate(sc, horizon=5.0, backend="compiled", **kw)
    assert fast.controllers == ref.controllers
    assert fast.controllers[0] == controller
    assert max_diff(fast, ref) < SIGNAL_TOL


def test_example2_rk45_same_steps_as_scipy(example2):
    ref = simulate(example2, backend="reference", method="RK45", rtol=1e-6, atol=1e-9)
    fast = simulate(example2, method="RK45", rtol=1e-6, atol=1e-9, backend="compiled")
    assert fast.stats["nfev"] == ref.stats["nfev"]
    assert max_diff(fast, ref) < 1e-9


def test_divergence_is_detected_with_partial_trajectory(example2):
    kw = {"horizon": 5.0, "divergence_bound": 5.0}
    ref = simulate(example2, backend="reference", **kw)
    fast = simulate(example2, backend="compiled", **kw)
    assert ref.status == fast.status == "diverged"
    assert fast.failure["signal"] == ref.failure["signal"]
    # step sizes differ in the last digits (error estimates summed in another order)
    assert fast.failure["time"] == pytest.approx(ref.failure["time"], rel=1e-6)
    assert abs(fast.failure["value"]) > 5.0
    assert fast.t.size == ref.t.size and fast.t[-1] == pytest.approx(fast.failure["time"])
    assert "exceeded the divergence bound 5" in fast.message


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_overflow_ends_as_nonfinite(example2):
    subs = tuple(
        s.__class__(
            s.model.__class__(
                tuple(1e200 * v for v in s.model.x0), s.model.psi, s.model.sensitivity
            ),
            s.controller,
        )
        for s in example2.subsystems
    )
    fast = simulate(
        example2.replace(subsystems=subs), backend="compiled", horizon=1.0, divergence_bound=1e308
    )
    # y^2 = inf in the adaptation law (26) at the first right-hand side evaluation
    assert fast.status == "nonfinite"
    assert fast.failure["time"] == 0.0 and fast.failure["signal"].startswith("Pihat")
    assert "NaN or infinite" in fast.message
    assert fast.t.size == 1


def test_max_nfev_budget(example2):
    fast = simulate(example2, backend="compiled", max_nfev=500)
    assert fast.status == "failed"
    assert "max_nfev = 500" in fast.message
    assert fast.stats["nfev"] > 500


def test_implicit_method_is_refused(example2):
    with pytest.raises(InputError, match="compiled backend runs RK23, RK45, Tsit5, DOP853"):
        simulate(example2, backend="compiled", method="Radau")


def test_example1_rk45_states_and_pihat():
    """Example 1 at the baseline script's settings (RK45 rtol 1e-6) on both paths."""
    kw = {"method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    ref = simulate("example1", backend="reference", **kw)
    fast = simulate("example1", backend="compiled", **kw)
    _check_example1(fast, ref)


@pytest.mark.slow
def test_example1_default_tolerances():
    ref = simulate("example1", backend="reference")
    fast = simulate("example1", backend="compiled")
    _check_example1(fast, ref)


def _check_example1(fast, ref):
    assert fast.status == ref.status == "ok"
    late = fast.t >= 5.0
    for n in fast.names:
        if n.startswith("x") and not n.startswith("xhat"):
            assert np.max(np.abs(fast[n][late] - ref[n][late])) < 1e-3, n
    for i in (1, 2):
        a, b = fast[f"Pihat{i}"][late], ref[f"Pihat{i}"][late]
        assert np.max(np.abs(a - b) / np.abs(b)) < 0.01


# ----------------------------------------------------------------------------- random scenarios
def random_scenario(N, orders, params, controller):
    """psi_{i,j} = p sin(x_{i,j}) + q x_{l,1} (l the next subsystem), phi = 1 + a sin(w t + c).

    A2 holds with k_{i,j} = |p| + |q|; b from (s + 1)^n (Hurwitz). One expression shape for
    every N and n_i, so all examples share one compiled module.
    """
    subs = []
    for i in range(1, N + 1):
        n = orders[i - 1]
        p, q, a, w, c, D, alpha, rho = params[i - 1]
        l = i % N + 1
        psi = [f"{p}*sin(x{i}_{j}) + {q}*x{l}_1" for j in range(1, n + 1)]
        ctrl = {
            "type": controller if controller != "domination" else "proposed",
            "D": D,
            "b": [float(math.comb(n, j)) for j in range(1, n + 1)],
            "alpha": [alpha] * n,
            "kappa": 0.02,
            "delta": 1.0,
            "rho": rho,
            "sigma": 1e-5,
            "k": [abs(p) + abs(q)] * n,
        }
        subs.append(
            {
                "x0": [0.3 * (-1) ** i] + [0.1] * (n - 1),
                "sensitivity": f"1 + {a}*sin({w}*t + {c})",
                "psi": psi,
                "controller": ctrl,
            }
        )
    sc = scenario_from_dict({"name": "random", "subsystems": subs, "horizon": 2.0})
    return with_domination(sc) if controller == "domination" else sc


subsystem_params = st.tuples(
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.floats(0.0, 0.4),
    st.floats(0.5, 5.0),
    st.floats(0.0, 3.0),
    st.floats(1.0, 3.0),
    st.floats(1.0, 5.0),
    st.floats(5.0, 50.0),
).map(lambda t: tuple(round(v, 3) for v in t))


@st.composite
def scenarios(draw):
    N = draw(st.integers(2, 3))
    orders = draw(st.lists(st.integers(2, 4), min_size=N, max_size=N))
    params = draw(st.lists(subsystem_params, min_size=N, max_size=N))
    controller = draw(st.sampled_from(["proposed", "nonadaptive", "domination"]))
    return random_scenario(N, orders, params, controller)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_random_smooth_scenarios_agree(sc):
    ref = simulate(sc, backend="reference")
    fast = simulate(sc, backend="compiled")
    assert fast.status == ref.status
    if ref.ok:
        assert max_scaled_diff(fast, ref) < SIGNAL_TOL


# ----------------------------------------------------------------------------- plant as data
def test_plant_is_data_programs_and_tables(example2):
    psi = codegen.psi_groups(example2.plant)
    phi = codegen.phi_groups(example2.plant)
    # (g/l_m) folded to one parameter with the reference path's own arithmetic
    coupled = [g for g in psi if g.n_foreign == 1]
    assert coupled[0].floats[0][0] == 9.8 / 9.0
    # three different sensitivities -> three phi shapes, psi_{i,1} = 0 shared by all
    assert len(phi) == 3
    assert any(len(g.ints) == 3 and g.floats == [[0.0]] * 3 for g in psi)
    # programs hold only opcodes of the evaluator and small integer arguments
    ops = set(codegen.OPCODES.values())
    for g in psi + phi:
        assert all(op in ops for op in g.program[0::2])


def test_engine_module_is_one_for_every_plant(example2, tmp_path, monkeypatch):
    """The engine's source names no plant: example 1, example 2 and a ring share it."""
    from resilient_dsc.sim.compiled import compile_plant

    monkeypatch.setenv("RESILIENT_DSC_CACHE", str(tmp_path))
    assert cache_dir() == tmp_path / "compiled"
    src = module_source()
    assert "laws.py + jitlaws.py" in src and "def psi_all" in src
    assert "eval(" not in src and "exec(" not in src
    compile_plant.cache_clear()
    try:
        mods = {compile_plant(load_scenario(n).plant).module for n in ("example1", "example2")}
        assert len(mods) == 1
        assert Path(next(iter(mods)).__file__).read_text() == src
    finally:
        compile_plant.cache_clear()


_FUNCS = ["sin", "cos", "tan", "exp", "log", "sqrt", "abs", "tanh", "sinh", "cosh", "atan"]
_FUNCS += ["sign", "ln"]
_CTRL = {"controller": {"type": "domination", "L": 2.0}}


@st.composite
def _expressions(draw, depth=0):
    """Random expression text over x1_1, x1_2, x2_1, u1, t and every function of the grammar."""
    leaf = st.sampled_from(["x1_1", "x1_2", "x2_1", "u1", "t", "0.7", "2.5", "(-1.3)"])
    if depth >= 3 or draw(st.booleans()):
        return draw(leaf)
    kind = draw(st.sampled_from(["bin", "pow", "fun", "fun2", "neg"]))
    a = draw(_expressions(depth + 1))
    if kind == "neg":
        return f"(-{a})"
    if kind == "fun":
        return f"{draw(st.sampled_from(_FUNCS))}({a})"
    b = draw(_expressions(depth + 1))
    if kind == "fun2":
        return f"{draw(st.sampled_from(['atan2', 'min', 'max']))}({a}, {b})"
    if kind == "pow":
        return f"({a})^{draw(st.sampled_from(['1', '2', '3', '4', '0.5', '1.5']))}"
    return f"({a} {draw(st.sampled_from(['+', '-', '*', '/']))} {b})"


_IEEE = {"atan": np.arctan, "atan2": np.arctan2, "ln": np.log, "abs": np.abs}


def _ieee_evaluate(e, env):
    """``expr.evaluate`` in NumPy's IEEE arithmetic: inf and NaN where ``math`` raises.

    Not ``theory.vector.evaluate_array``: that one takes NumPy's ``minimum``/``maximum``/
    ``sign`` and ``power``, which treat NaN and negative bases otherwise than the grammar's
    functions and the engine's ``_pow``; here only the operations Python refuses change."""
    from resilient_dsc.expr import FUNCTIONS, Binary, Call, Num, Unary, Var, evaluate

    if isinstance(e, Num | Var):
        return np.float64(evaluate(e, env))
    if isinstance(e, Unary):
        v = _ieee_evaluate(e.operand, env)
        return -v if e.op == "-" else v
    if isinstance(e, Binary):
        a, b = _ieee_evaluate(e.left, env), _ieee_evaluate(e.right, env)
        if e.op == "**":
            return np.float64(evaluate(Binary("**", Num(float(a)), Num(float(b))), {}))
        return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[e.op](a, b)
    assert isinstance(e, Call)
    args = [_ieee_evaluate(a, env) for a in e.args]
    fn = _IEEE.get(e.func) or getattr(np, e.func, None)
    if fn is None or e.func in ("min", "max", "sign"):
        fn = FUNCTIONS[e.func][1]  # no domain errors: the grammar's own
    return np.float64(fn(*args))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@example("log((-1.3)) * x1_1", 0.5, 0.0, 0.0, 0.0)  # a constant math raises on: not folded
@example("sin(exp(log(x1_1)))", 0.0, 0.0, 0.0, 0.0)  # log(0) = -inf, exp(-inf) = 0: finite
@example("((t / (-x1_1)) + x1_1)", 0.0, 0.0, 0.0, 0.0)  # t / -0 = -inf (IEEE)
@given(_expressions(), st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3))
def test_evaluator_matches_the_reference_interpreter(text, x11, x12, x21, u1):
    """psi_{1,2} as a program on the compiled evaluator == expr.evaluate (same IEEE ops), and
    its fused program (registers, leaf operands, the trig table) == its plain postfix
    program bit for bit (more in test_plant_eval.py)."""
    from resilient_dsc.expr import evaluate
    from resilient_dsc.sim.compiled import compile_plant

    sc = scenario_from_dict(
        {
            "name": "evaluator",
            "subsystems": [
                {"x0": [0.1, 0.0], "sensitivity": "1", "psi": ["0", text], **_CTRL},
                {"x0": [0.2, 0.0], "sensitivity": "1", "psi": ["0", "0"], **_CTRL},
            ],
        }
    )
    cp = compile_plant(sc.plant)
    x = np.array([x11, x12, x21, 0.0])
    u = np.array([u1, 0.0])
    out = np.full(4, np.nan)
    t = 0.3
    cp.module._psi_call(t, x, u, out, cp.psi.it, cp.psi.ft, cp.psi.meta)
    plain = codegen.tables(codegen.psi_groups(sc.plant, fuse=False))
    out_plain = np.full(4, np.nan)
    cp.module._psi_call(t, x, u, out_plain, plain.it, plain.ft, plain.meta)
    assert np.array_equal(out, out_plain, equal_nan=True), text  # fused == postfix, bitwise
    env = {"x1_1": x11, "x1_2": x12, "x2_1": x21, "x2_2": 0.0, "u1": u1, "t": t}
    got = out[1]
    tree = sc.plant.subsystems[0].psi[1]
    try:
        want = evaluate(tree, env)
    except (ValueError, OverflowError):  # Python raises where IEEE arithmetic gives inf/NaN,
        with np.errstate(all="ignore"):  # which later operations may make finite again
            want = float(_ieee_evaluate(tree, env))  # (sin(exp(log(0))) = 0)
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12), text


def test_resolve_then_compile_uses_the_law_functions():
    from resilient_dsc.control import laws
    from resilient_dsc.sim._fast import jitlaws

    assert jitlaws.dsc_rhs.py_func.__code__ is laws.dsc_rhs.__code__
    assert jitlaws.domination_rhs.py_func.__code__ is laws.domination_rhs.__code__
    sc = load_scenario("example2")
    assert len(resolve_gains(sc, None)) == 3


# ----------------------------------------------------------------------------- outputs, signals
BASE = {"method": "RK45", "rtol": 1e-6, "atol": 1e-9}


def _summary_close(a: list[dict], b: list[dict], rel=1e-9, abs_=1e-12) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k, va in ra.items():
            vb = rb[k]
            if isinstance(va, float) and isinstance(vb, float):
                assert va == pytest.approx(vb, rel=rel, abs=abs_, nan_ok=True), k
            else:
                assert va == vb, k


def _python_outputs(scenario, result):
    """u, y, phi recomputed in Python (ClosedLoop.outputs) from the result's states."""
    from resilient_dsc.control import make_controller
    from resilient_dsc.sim.closed_loop import ClosedLoop

    loop = ClosedLoop(scenario.plant, [make_controller(g) for g in resolve_gains(scenario, None)])
    X = np.column_stack([result[n] for n in loop.state_names()])
    rows = [loop.outputs(float(t), x) for t, x in zip(result.t, X, strict=True)]
    return {g: np.array([r[k] for r in rows]) for k, g in enumerate(("u", "y", "phi"))}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_driver_outputs_equal_the_python_outputs(name):
    """u_i, y_i, phi_i recorded by the driver == ClosedLoop.outputs of the same states."""
    sc = load_scenario(name)
    fast = simulate(sc, horizon=2.0, backend="compiled", **BASE)
    py = _python_outputs(sc, fast)
    for g, values in py.items():
        for i in range(sc.N):
            col = fast[f"{g}{i + 1}"]
            scale = max(1.0, float(np.max(np.abs(values[:, i]))))
            assert np.max(np.abs(col - values[:, i])) < 1e-12 * scale, f"{g}{i + 1}"


def test_every_column_of_example2_agrees(example2):
    """Same steps as the reference path: every column (states, u, y, phi) and the summary."""
    ref = simulate(example2, backend="reference", horizon=4.0, **BASE)
    fast = simulate(example2, horizon=4.0, backend="compiled", **BASE)
    assert fast.names == ref.names
    assert {"u1", "y2", "phi3"} <= set(fast.names)
    assert fast.stats["nfev"] == ref.stats["nfev"]
    for n in ref.names:
        scale = max(1.0, float(np.max(np.abs(ref[n]))))
        assert np.max(np.abs(fast[n] - ref[n])) < 1e-9 * scale, n
    _summary_close(fast.summary(), ref.summary(), rel=1e-8, abs_=1e-10)


def test_every_column_of_a_user_scenario_agrees():
    sc = random_scenario(3, [2, 3, 4], [(0.3, -0.2, 0.3, 2.0, 1.0, 2.0, 3.0, 20.0)] * 3, "proposed")
    ref = simulate(sc, backend="reference")
    fast = simulate(sc, backend="compiled")
    assert fast.names == ref.names
    assert max_diff(fast, ref) < SIGNAL_TOL
    _summary_close(fast.summary(), ref.summary(), rel=1e-6, abs_=1e-8)


def test_compiled_metrics_equal_the_formula_on_the_signals(example2):
    """result.metrics (compiled, every subsystem) == summary() recomputed from the signals."""
    from dataclasses import replace

    for kw in ({}, {"divergence_bound": 5.0}):
        fast = simulate(example2, horizon=8.0, backend="compiled", **BASE, **kw)
        assert fast.metrics is not None
        recomputed = replace(fast, metrics=None).summary()
        _summary_close(fast.summary(), recomputed, rel=1e-12, abs_=1e-14)
    assert fast.status == "diverged"
    assert all(r["settling_time"] is None for r in fast.summary())


@pytest.mark.parametrize("method", ["RK45", "DOP853", "ROS34PW2"])
def test_split_run_is_identical_to_one_call(example2, method):
    """Progress splits the driver call into pieces; the carry makes it the same run."""
    calls = []
    kw = {**BASE, "method": method}
    whole = simulate(example2, horizon=6.0, backend="compiled", **kw)
    split = simulate(
        example2,
        horizon=6.0,
        backend="compiled",
        progress=lambda t, t_end, nfev: calls.append((t, t_end, nfev)),
        **kw,
    )
    assert len(calls) > 3
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    assert calls[-1][0] == 6.0 and calls[-1][2] == split.stats["nfev"]
    assert split.stats["nfev"] == whole.stats["nfev"]
    assert split.stats["steps"] == whole.stats["steps"]
    assert split.names == whole.names
    for n in whole.names:
        assert np.array_equal(split[n], whole[n]), n
    assert split.summary() == whole.summary()
    # a failure inside a piece ends the run there, with the same partial trajectory
    kw = {**kw, "horizon": 6.0, "divergence_bound": 5.0, "backend": "compiled"}
    a = simulate(example2, **kw)
    b = simulate(example2, progress=lambda *_: None, **kw)
    assert a.status == b.status == "diverged" and a.failure == b.failure
    assert np.array_equal(a.t, b.t) and np.array_equal(a["x1_1"], b["x1_1"])


def test_selected_signals_equal_the_full_run(example2):
    full = simulate(example2, horizon=3.0, backend="compiled", **BASE)
    some = simulate(
        example2, horizon=3.0, backend="compiled", signals=["u2", "x3_1", "Pihat1", "y1"], **BASE
    )
    assert set(some.names) == {"u2", "x3_1", "Pihat1", "y1"}
    for n in some.names:
        assert np.array_equal(some[n], full[n]), n
    assert some.summary() == full.summary()  # every subsystem, from compiled code
    with pytest.raises(InputError, match="no signal 'x9_1'"):
        simulate(example2, horizon=1.0, backend="compiled", signals=["x9_1"], **BASE)
    with pytest.raises(InputError, match="signals: selecting signals needs backend='compiled'"):
        simulate(example2, horizon=1.0, signals=["x1_1"], backend="reference", **BASE)


def test_cli_large_ring_writes_metrics_and_a_selection(tmp_path, capsys, monkeypatch):
    """Above the size limit `run` keeps a selection, all metrics, Parquet; says so."""
    import json

    import pyarrow.parquet as pq

    from resilient_dsc.cli import main
    from resilient_dsc.commands import run as run_cmd

    monkeypatch.setattr(run_cmd, "FULL_VALUES", 1000)
    monkeypatch.setattr(run_cmd, "CSV_VALUES", 100)
    out = tmp_path / "ring"
    code = main(
        ["run", "ring:12", "--backend", "compiled", "--horizon", "1", "--no-plots"]
        + ["--out", str(out), "--method", "RK45", "--rtol", "1e-6", "--atol", "1e-9"]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "keeping x_i1 and u_i of subsystems 1..3" in err and "Parquet" in err
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["subsystems"]) == 12
    table = pq.read_table(out / "trajectory.parquet")
    assert table.column_names[:4] == ["t", "x1_1", "x2_1", "x3_1"]
    assert not (out / "trajectory.csv").exists()
    code = main(
        ["run", "ring:12", "--backend", "compiled", "--horizon", "1", "--no-plots"]
        + ["--out", str(out), "--signals", "x5_2,u7", "--format", "csv"]
    )
    assert code == 0
    head = (out / "trajectory.csv").read_text().splitlines()[0]
    assert head == "t,x5_2,u7"
    assert not (out / "trajectory.parquet").exists()


def test_every_integrator_is_a_stepper_of_the_one_step_loop():
    """The explicit pairs, ROS34PW2 and LSODA run the same loop code (sampling, counters,
    carry, budget and divergence checks), each with its own stepper swapped in."""
    from resilient_dsc.sim._fast.modules import engine_module

    mod = engine_module()
    loops = [mod.integrate_carry, mod.integrate_carry_par, mod.rosenbrock_carry, mod.lsoda_carry]
    assert {fn.py_func.__code__ for fn in loops} == {mod._drive.__code__}
    steps = {fn.py_func.__globals__["_stepper_step"].py_func.__code__ for fn in loops}
    assert len(steps) == 3  # the parallel twin runs the explicit pairs' step, compiled again


@pytest.mark.parametrize("method", ["RK45", "DOP853", "ROS34PW2", "LSODA"])
def test_the_shared_checks_end_every_method_alike(example2, method):
    """Divergence and the RHS budget: one failure report, whatever the stepper."""
    ref_method = "Radau" if method == "ROS34PW2" else method  # a stiff method of SciPy's
    ref = simulate(example2, backend="reference", method=ref_method, divergence_bound=1.2)
    fast = simulate(example2, backend="compiled", method=method, divergence_bound=1.2)
    assert fast.status == ref.status == "diverged"
    assert fast.failure["signal"] == ref.failure["signal"]
    assert fast.failure["time"] == pytest.approx(ref.failure["time"], abs=0.05)
    assert "divergence bound 1.2" in fast.message
    assert fast.t[-1] == fast.failure["time"] and abs(fast[fast.failure["signal"]][-1]) > 1.2
    budget = simulate(example2, backend="compiled", method=method, max_nfev=300)
    assert budget.status == "failed" and "max_nfev = 300" in budget.message
    assert 300 < budget.stats["nfev"] < 400  # ends with the step that overran it


def test_a_constant_math_refuses_compiles_and_the_run_names_it():
    """``log(-1.3)`` is NaN in IEEE arithmetic: the compiled plant is built (the constant is
    left to the evaluator, not folded by ``math``, which raises) and both paths end the run
    naming the subsystem, the signal and the time."""
    ctrl = {"controller": {"type": "domination", "L": 2.0}}
    sc = scenario_from_dict(
        {
            "name": "domain",
            "subsystems": [
                {"x0": [0.1, 0.0], "sensitivity": "1", "psi": ["0", "log(-1.3) * x1_1"], **ctrl},
                {"x0": [0.2, 0.0], "sensitivity": "1", "psi": ["0", "0"], **ctrl},
            ],
        }
    )
    for backend in ("compiled", "reference"):
        r = simulate(sc, backend=backend, horizon=1.0)
        assert r.status == "nonfinite", backend
        assert "subsystem 1, signal x1_2 = nan at t = 0 s" in r.message, (backend, r.message)
