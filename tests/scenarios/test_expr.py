"""The safe expression compiler: grammar, refusals, emitted code, derivatives."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc.expr import (
    EMIT_NAMESPACE,
    ExpressionError,
    diff,
    emit,
    evaluate,
    parse,
    variables_of,
)

VARS = frozenset({"t", "x1_1", "x1_2", "u1"})


def compiled(text: str):
    e = parse(text, VARS, {"g": 9.8})
    src = "def f(t, x11, x12, u1):\n    return " + emit(
        e, {"t": "t", "x1_1": "x11", "x1_2": "x12", "u1": "u1"}
    )
    ns = dict(EMIT_NAMESPACE)
    exec(compile(src, "<test>", "exec"), ns)  # generated from the safe tree
    return e, ns["f"]


@pytest.mark.parametrize(
    "text",
    [
        "0.7*sin(x1_1**2)*x1_2 + 0.3*x1_1",
        "1.3*log(1 + x1_1**2) + sin(t + u1**2)*x1_2",
        "x1_1*sin(x1_2**2*t) / ((1 - 2*x1_2)**2 + x1_2**2)",
        "g*tanh(x1_1) - sqrt(1 + x1_2^2) + abs(u1) + exp(-t) + ln(2 + cos(t))",
        "atan2(x1_1, 1 + x1_2**2) + min(x1_1, u1) - max(t, 1) + sign(x1_2) + atan(t)",
        "sinh(x1_1)/cosh(x1_1) - tan(0.1*x1_2) + (-x1_1)**3 + +u1",
        "x1_1**0.5 + x1_1**-2",
    ],
)
def test_emitted_code_agrees_with_the_interpreter(text):
    e, f = compiled(text)
    for vals in [(0.3, 0.4, -0.2, 1.5), (2.0, -0.7, 0.9, -3.0), (0.0, 0.5, 0.25, 0.1)]:
        env = dict(zip(("t", "x1_1", "x1_2", "u1"), vals, strict=True))
        a, b = evaluate(e, env), f(*vals)
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-14, abs=1e-300)


def test_caret_is_power_and_constants_fold():
    e = parse("2^3 + g", frozenset(), {"g": 1.5})
    assert evaluate(e, {}) == 9.5  # ^ binds as power, not as Python's XOR
    assert evaluate(parse("-x1_1^2", VARS), {"x1_1": 3.0}) == -9.0
    assert evaluate(parse("2^3^2", frozenset()), {}) == 512.0
    assert variables_of(parse("x1_1*t + 3", VARS)) == {"x1_1", "t"}


def test_negative_base_fractional_power_is_nan_not_complex():
    e, f = compiled("x1_1**0.5")
    assert math.isnan(f(0.0, -4.0, 0.0, 0.0))
    assert math.isnan(evaluate(e, {"x1_1": -4.0}))


def test_division_by_a_signed_zero_is_ieee():
    """a / (+-0) = sign(a) sign(0) inf, 0 / 0 = NaN: what the compiled evaluator computes."""
    e = parse("t / x1_1", VARS)
    assert evaluate(e, {"t": 0.3, "x1_1": 0.0}) == math.inf
    assert evaluate(e, {"t": 0.3, "x1_1": -0.0}) == -math.inf
    assert evaluate(e, {"t": -0.3, "x1_1": -0.0}) == math.inf
    assert math.isnan(evaluate(e, {"t": 0.0, "x1_1": -0.0}))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("__import__('os').system('true')", "allowed"),
        ("__import__('os')", "not allowed"),
        ("x1_1.real", "attribute"),
        ("(lambda: 1)()", "calls of the whitelisted"),
        ("lambda q: q", "lambda"),
        ("[1, 2][0]", "subscripts"),
        ("x1_1 if t else 0", "conditional"),
        ("x1_1 > 0", "comparisons"),
        ("[q for q in (1, 2)]", "comprehensions"),
        ("'abc'", "only numbers"),
        ("open('f')", "not allowed"),
        ("eval('1')", "not allowed"),
        ("sin(x1_1, t)", "takes 1 argument"),
        ("sin(x=1)", "keyword"),
        ("y", "unknown name 'y'"),
        ("sin", "must be called"),
        ("x1_1 and t", "boolean"),
        ("(q := 3)", "assignment"),
        ("f'{t}'", "f-strings"),
        ("x1_1 // 2", "FloorDiv"),
        ("x1_1 +", "syntax error"),
        ("", "empty"),
        ("True", "only numbers"),
        ("1" + "+1" * 6000, "longer than"),
        ("(" * 300 + "1" + ")" * 300, "nested deeper|cannot be parsed|syntax error"),
    ],
)
def test_refused_with_a_reason(text, match):
    with pytest.raises(ExpressionError, match=match):
        parse(text, VARS)


def test_hint_explains_a_refused_name():
    with pytest.raises(ExpressionError, match="subsystem 2's state"):
        parse("x2_2", VARS, hint=lambda n: "x2_2 is subsystem 2's state")


@pytest.mark.parametrize(
    "text",
    [
        "1 + 0.28*cos(12*t)",
        "1 + 0.44*(sin(3*t) + sin(t))",
        "exp(-t)*t**2 + sqrt(1 + t) + log(2 + t) + tanh(t)",
        "atan(t)/(1 + t**2) + sinh(0.1*t) - cosh(0.1*t) + tan(0.2*t)",
        "abs(t - 1.5) + min(t, 2) + max(t, 0.5) + atan2(t, 2) + 2**t + t**t",
    ],
)
def test_symbolic_derivative_matches_central_differences(text):
    e = parse(text, frozenset({"t"}))
    d = diff(e, "t")
    for t in (0.3, 1.1, 2.7, 4.0):
        h = 1e-6
        fd = (evaluate(e, {"t": t + h}) - evaluate(e, {"t": t - h})) / (2 * h)
        assert evaluate(d, {"t": t}) == pytest.approx(fd, rel=1e-6, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(a=st.floats(-3, 3), w=st.floats(0.1, 20), p=st.floats(0, 6.3), t=st.floats(0, 20))
def test_derivative_of_sinusoidal_sensitivity(a, w, p, t):
    e = parse(f"1 + {a!r}*sin({w!r}*t + {p!r})", frozenset({"t"}))
    assert evaluate(diff(e, "t"), {"t": t}) == pytest.approx(
        a * w * math.cos(w * t + p), rel=1e-12, abs=1e-12
    )
