"""The plant evaluator (sim/_fast/plant_eval_src.py) and its programs (sim/_fast/codegen.py).

The fused programs (an accumulator, leaf operands read directly, repeated sub-expressions in
registers) must give *bit for bit* the values of the plain postfix programs of the same trees
(``fuse=False``), which perform the reference path's operations in its order: so the step
sequences of every integrator are unchanged by the fusion.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from resilient_dsc.expr import evaluate
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.sim._fast import codegen
from resilient_dsc.sim._fast.system import system_tuple
from resilient_dsc.sim.compiled import compile_plant, prepare
from resilient_dsc.sim.simulate import resolve_gains

ROOT = Path(__file__).resolve().parents[2]
_CTRL = {"controller": {"type": "domination", "L": 2.0}}


def _plant(text: str):
    """Two second-order subsystems; psi_{1,2} = ``text`` (it may read x1_1, x1_2, x2_1, u1, t)."""
    return scenario_from_dict(
        {
            "name": "evaluator",
            "subsystems": [
                {"x0": [0.1, 0.0], "sensitivity": "1", "psi": ["0", text], **_CTRL},
                {"x0": [0.2, 0.0], "sensitivity": "1", "psi": ["0", "0"], **_CTRL},
            ],
        }
    ).plant


def _psi(plant, x, u, t, fuse: bool) -> np.ndarray:
    tab = codegen.tables(codegen.psi_groups(plant, fuse=fuse))
    out = np.full(plant.n_states, np.nan)
    compile_plant(plant).module._psi_call(t, x, u, out, tab.it, tab.ft, tab.meta)
    return out


# every operator of the accumulator machine, by expression that makes the emitter use it
E = "sin(x1_1 * x2_1)"  # a non-leaf sub-expression, repeated: a register
TARGETED = [
    f"({E} {b} 0.7)"
    for b in "+-*/"  # acc (op) parameter
] + [f"({E} {b} x1_2)" for b in "+-*/"]  # acc (op) state
TARGETED += [f"({E} {b} {E})" for b in "+-*/"]  # acc (op) register
TARGETED += [f"(0.7 {b} {E})" for b in "+-*/"]  # parameter (op) acc
TARGETED += [f"(x2_1 {b} {E})" for b in "+-*/"]  # state (op) acc
TARGETED += [f"({E} * ({E} {b} cos(x1_2 * t)))" for b in "+-*/"]  # register (op) acc
TARGETED += [f"(cos(x1_2 * t) {b} (x1_1 - u1))" for b in "+-*/"]  # stack (op) acc
TARGETED += [f"{f}(exp(x1_1 * 0.3), x2_1 - 1)" for f in ("atan2", "min", "max")]
TARGETED += ["(x1_2 + 1.5)^1.5", "(x1_2 + 0.5)^2", "(x1_2 - 2)^3", "(x1_2 * u1)^4"]
TARGETED += [f"{f}(x1_1 * 0.4 + 0.1)" for f in ("sin", "cos", "tan", "exp", "log", "ln")]
TARGETED += [f"{f}(x1_1 * 0.4 + 0.1)" for f in ("sqrt", "abs", "tanh", "sinh", "cosh")]
TARGETED += ["atan(x1_1 - 0.2)", "sign(x1_2 - 0.1)", "-(x1_1 * t)", "sin(x1_2) * cos(x2_1)"]
TARGETED += [f"atan2({E}, {E})", f"{E} + sin({E})", "u1 + t", "t * 2.0"]


def test_targeted_expressions_use_every_operator():
    used: set[int] = set()
    for text in TARGETED:
        for g in codegen.psi_groups(_plant(text)):
            used.update(g.program[0::2])
    names = {v: k for k, v in codegen.OPCODES.items()}
    assert {names[c] for c in set(codegen.OPCODES.values()) - used} == set()


@pytest.mark.parametrize("text", TARGETED)
def test_every_operator_is_bit_identical_to_postfix_and_matches_the_interpreter(text):
    plant = _plant(text)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-2, 2, 3), [0.0]])
        u = np.array([rng.uniform(-3, 3), 0.0])
        t = float(rng.uniform(0, 5))
        fused, plain = _psi(plant, x, u, t, True), _psi(plant, x, u, t, False)
        assert np.array_equal(fused, plain, equal_nan=True), text
        env = {"x1_1": x[0], "x1_2": x[1], "x2_1": x[2], "x2_2": 0.0, "u1": u[0], "t": t}
        try:
            want = evaluate(plant.subsystems[0].psi[1], env)
        except (ValueError, OverflowError):  # Python raises where IEEE gives inf/NaN
            assert not math.isfinite(fused[1]), text
            continue
        assert fused[1] == pytest.approx(want, rel=1e-12, abs=1e-12, nan_ok=True), text


_LEAF = st.sampled_from(["x1_1", "x1_2", "x2_1", "u1", "t", "0.7", "2.5", "(-1.3)"])


@st.composite
def _sums_of_repeats(draw):
    """Expressions with repeated sub-expressions (registers) and leaf operands."""
    parts = draw(st.lists(st.sampled_from(["sin", "cos", "tanh", "exp"]), min_size=1))
    subs = [f"{f}({draw(_LEAF)} {draw(st.sampled_from('+-*/'))} {draw(_LEAF)})" for f in parts]
    text = draw(st.sampled_from(subs))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from("+-*/"))
        a, b = draw(st.sampled_from(subs + [text])), draw(_LEAF)
        text = f"({text} {op} {a})" if draw(st.booleans()) else f"({b} {op} ({a} {op} {text}))"
    return text


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_sums_of_repeats(), st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2))
def test_fused_programs_are_bit_identical_to_postfix(text, x11, x12, x21):
    plant = _plant(text)
    x = np.array([x11, x12, x21, 0.0])
    u = np.array([0.4, 0.0])
    assert np.array_equal(_psi(plant, x, u, 0.3, True), _psi(plant, x, u, 0.3, False), True)


def test_repeats_are_computed_once():
    """Example 2's sin(x_{i,1}) and sin x_{i,1} cos x_{i,1}: registers, not recomputed."""
    groups = codegen.psi_groups(load_scenario("example2").plant)
    three = max(groups, key=lambda g: len(g.program))  # psi_{2,2}: two neighbours
    plain = codegen.psi_groups(load_scenario("example2").plant, fuse=False)
    assert len(three.program) < len(max(plain, key=lambda g: len(g.program)).program) / 1.7
    # the trig table: sin and cos of x_{1,1}, x_{2,1}, x_{3,1}, once each for all members
    table = [g for g in groups if g.kind != 0]
    assert [(g.kind, sorted(r[1] for r in g.ints)) for g in table] == [
        (1, [0, 2, 4]),
        (2, [0, 2, 4]),
    ]
    assert sorted(r[0] for g in table for r in g.ints) == list(range(6))
    assert three.trig == (
        ("sin", "_o1"),
        ("sin", "_f0"),
        ("cos", "_f0"),
        ("cos", "_o1"),
        ("sin", "_f1"),
        ("cos", "_f1"),
    )


SCENARIOS = ["example1", "example2", "ring:7"]
#: every shipped scenario file with an expression plant and controller tables (a plant FMU
#: has no programs; a plant file for ``design`` has no gains yet)
SCENARIOS += [
    str(p)
    for p in sorted((ROOT / "examples").glob("*.toml"))
    if "[plant]" not in p.read_text() and "[subsystems.controller]" in p.read_text()
]
SCENARIOS += [str(ROOT / "benchmarks" / "data" / "user3x3.toml")]


@pytest.mark.parametrize("name", SCENARIOS, ids=lambda n: Path(n).stem)
def test_compiled_rhs_is_bit_identical_to_postfix_programs(name):
    """The whole compiled RHS (psi, phi, controllers) of every shipped scenario: the fused
    programs give the very same doubles as the plain postfix ones."""
    sc = load_scenario(name)
    prep = prepare(sc.plant, resolve_gains(sc, None))
    S = prep.S
    plain = system_tuple(
        codegen.tables(codegen.psi_groups(sc.plant, fuse=False)),
        codegen.tables(codegen.phi_groups(sc.plant, fuse=False)),
        prep.layout,
        S.controller_params,
        S.phi_overrides,
        S.u_max,
    )
    mod = prep.plant.module
    X0 = mod.initial_state(S, prep.x0, 0.0)
    rng = np.random.default_rng(3)
    N = sc.plant.N
    for k in range(6):
        X = X0 * (1 + 0.3 * rng.standard_normal(X0.size)) + 0.1 * rng.standard_normal(X0.size)
        t = 0.37 * k
        got = [np.empty_like(X), np.zeros(N), np.zeros(N)]
        want = [np.empty_like(X), np.zeros(N), np.zeros(N)]
        mod._rhs_call(t, X, got[0], S, got[1], got[2])
        mod._rhs_call(t, X, want[0], plain, want[1], want[2])
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a, b, equal_nan=True)
        assert np.all(np.isfinite(got[0]))


def test_phi_is_cached_by_t_under_the_tag_of_its_tables():
    """``_phi`` reads phi_i(t) back from the tail of the stack only for the same ``t`` and the
    tag of the same phi tables (a stale tail of another plant never matches)."""
    sc = load_scenario("example2")
    prep = prepare(sc.plant, resolve_gains(sc, None))
    S, mod, N = prep.S, prep.plant.module, sc.plant.N
    X = mod.initial_state(S, prep.x0, 0.0)
    dX, u, phi = np.empty_like(X), np.zeros(N), np.zeros(N)
    mod._outputs_call(0.5, X, dX, S, u, phi)
    fresh = phi.copy()
    c0 = S.stack.size - N - 2
    assert S.stack[c0] == 0.5 and S.stack[c0 + 1] == S.phi_floats[-1] >= 2.0
    assert np.array_equal(S.stack[c0 + 2 :], fresh)
    S.stack[c0 + 2 :] = 7.0  # a planted value is read back at the same t and tag ...
    mod._outputs_call(0.5, X, dX, S, u, phi)
    assert np.all(phi == 7.0)
    S.stack[c0 + 1] = 2.5  # ... but not under another tag
    mod._outputs_call(0.5, X, dX, S, u, phi)
    assert np.array_equal(phi, fresh)


def test_phi_replaced_everywhere_runs_no_program_and_leaves_the_cache():
    """With every phi_i replaced by ``1 + a sin(w t + p_i)`` (``PH_SINE``: the sweep and tuning
    axes) ``_phi`` gives exactly that profile without running the scenario's programs: the
    cache tail is left as it was. One subsystem left to the scenario runs them again."""
    from resilient_dsc.sim._fast.contract import PH_AMP, PH_FREQ, PH_MODE, PH_PHASE, PH_SINE

    sc = load_scenario("example2")
    prep = prepare(sc.plant, resolve_gains(sc, None))
    mod, N = prep.plant.module, sc.plant.N
    ph = prep.S.phi_overrides.copy()
    ph[:, PH_MODE], ph[:, PH_AMP], ph[:, PH_FREQ] = PH_SINE, 0.4, 3.0
    ph[:, PH_PHASE] = [0.0, 1.0, 2.0]
    S = prep.S._replace(phi_overrides=ph, stack=np.full_like(prep.S.stack, -7.0))
    X = mod.initial_state(S, prep.x0, 0.0)
    dX, u, phi = np.empty_like(X), np.zeros(N), np.zeros(N)
    t = 0.37
    mod._outputs_call(t, X, dX, S, u, phi)
    assert phi.tolist() == [1.0 + 0.4 * math.sin(3.0 * t + p) for p in (0.0, 1.0, 2.0)]
    c0 = S.stack.size - N - 2
    assert np.all(S.stack[c0:] == -7.0)  # no program ran, nothing was cached
    ph[1, PH_MODE], ph[1, PH_AMP] = prep.S.phi_overrides[1, PH_MODE], 1.0  # phi_2: the scenario's
    mod._outputs_call(t, X, dX, S, u, phi)
    assert S.stack[c0] == t and S.stack[c0 + 1] == S.phi_floats[-1]
    assert phi[0] == 1.0 + 0.4 * math.sin(3.0 * t) and phi[1] == S.stack[c0 + 3]
