"""Fuzz of the safe expression compiler (``expr.py``).

* Expressions drawn from the grammar parse, and their tree evaluates like the drawn tree.
* Token-mutated expressions (hostile tokens: dunder names, attributes, lambdas,
  comprehensions, strings, huge exponents, deep parentheses) end in a tree or
  :class:`ExpressionError` within the CPU guard — never another exception.
* Whatever parses is emitted as source that names only the caller's slots and the fixed
  function table (no character of the user's text reaches the interpreter), compiles,
  evaluates to a float (or a math error), and differentiates.
* The same texts inside a scenario end in a Scenario or a ``FILE: FIELD: message`` error.
"""

from __future__ import annotations

import ast
import copy
import math

import pytest
from fuzz._fuzz import (
    COUNTS,
    FAST,
    HOSTILE_TEXT,
    SLOW,
    bounded,
    check_outcome,
    event,
    shipped_table,
)
from hypothesis import given
from hypothesis import strategies as st

from resilient_dsc.expr import (
    EMIT_NAMESPACE,
    FUNCTIONS,
    MAX_DEPTH,
    Expr,
    ExpressionError,
    diff,
    emit,
    evaluate,
    parse,
    variables_of,
)
from resilient_dsc.scenarios import Scenario, scenario_from_dict

VARS = frozenset({"t", "x1_1", "x1_2", "x2_1", "u1"})
CONSTS = {"g": 9.8, "c_1": 0.25}
SLOTS = {"t": "t", "x1_1": "x[0]", "x1_2": "x[1]", "x2_1": "x[2]", "u1": "u"}
ENV = {"t": 0.3, "x1_1": 0.7, "x1_2": -1.1, "x2_1": 2.5, "u1": -0.4}
MATH_ERRORS = (ValueError, OverflowError, ZeroDivisionError)

# ----------------------------------------------------------------------------- grammar
_numbers = st.one_of(
    st.integers(min_value=0, max_value=10**6).map(str),
    st.floats(min_value=0, max_value=1e6, allow_nan=False).map(repr),
    st.sampled_from(["1e3", "2.5e-3", "0.5", ".5", "1_000", "0x1F", "9"]),
)
_leaves = st.one_of(_numbers, st.sampled_from(sorted(VARS)), st.sampled_from(sorted(CONSTS)))


def _extend(inner):
    binop = st.tuples(st.sampled_from(["+", "-", "*", "/", "**", "^"]), inner, inner)
    unop = st.tuples(st.sampled_from(["-", "+"]), inner)
    call = st.sampled_from(sorted(FUNCTIONS)).flatmap(
        lambda f: st.tuples(
            st.just(f),
            st.lists(inner, min_size=FUNCTIONS[f][0], max_size=FUNCTIONS[f][0]).map(tuple),
        )
    )
    return st.one_of(
        binop.map(lambda b: ("bin", *b)),
        unop.map(lambda u: ("un", *u)),
        call.map(lambda c: ("call", *c)),
    )


trees = st.recursive(_leaves, _extend, max_leaves=25)


def render(node, space: str = "") -> str:
    """Fully parenthesised text of a drawn tree (``^`` and ``**`` both power)."""
    if isinstance(node, str):
        return node
    if node[0] == "bin":
        _, op, a, b = node
        return f"({render(a, space)}{space}{op}{space}{render(b, space)})"
    if node[0] == "un":
        return f"({node[1]}{render(node[2], space)})"
    return f"{node[1]}({', '.join(render(a, space) for a in node[2])})"


def reference(node) -> float:
    """The drawn tree's value with the compiler's float semantics (see expr.evaluate)."""
    if isinstance(node, str):
        if node in ENV:
            return ENV[node]
        if node in CONSTS:
            return CONSTS[node]
        return float(ast.literal_eval(node))
    if node[0] == "un":
        v = reference(node[2])
        return -v if node[1] == "-" else v
    if node[0] == "bin":
        _, op, a, b = node
        return evaluate(
            parse(f"(A){'**' if op == '^' else op}(B)", {"A", "B"}),
            {"A": reference(a), "B": reference(b)},
        )
    return float(FUNCTIONS[node[1]][1](*(reference(a) for a in node[2])))


# ----------------------------------------------------------------------------- mutation
HOSTILE_TOKENS = [
    "__import__",
    "__class__",
    "__builtins__",
    "os",
    "eval",
    "exec",
    "open",
    "globals",
    ".",
    ".real",
    ".__class__",
    "lambda",
    "lambda x:",
    ":",
    "for",
    "in",
    "if",
    "else",
    "[",
    "]",
    "{",
    "}",
    "(",
    ")",
    ",",
    "*",
    "**",
    "^",
    "//",
    "%",
    "@",
    "<<",
    "&",
    "|",
    "~",
    "not",
    "and",
    "==",
    "<",
    ":=",
    "'",
    '"',
    "'s'",
    "b'x'",
    "f'{t}'",
    "\\",
    "#",
    "\n",
    "\t",
    "\x00",
    ";",
    "9**9**9",
    "9^9^9",
    "1e309",
    "1e-400",
    "10**400",
    "nan",
    "inf",
    "True",
    "None",
    "...",
    "x9_9",
    "u2",
    "x1_3",
    "𝑡",
    "é",
    "(" * 250,
    ")" * 250,
    "-" * 300,
    "sin",
    "atan2(",
    "min(*",
    "t",
    "1",
    "+",
    "-",
    "0",
    "x1_1",
    "g",
    "2.5",
    "sin(",
    "exp(",
    "sqrt(",
    "log(",
    "abs(",
    "yield",
    "await",
    "async",
    "del",
    "import",
    "key=",
    "**{}",
]


def _tokens(text: str) -> list[str]:
    out, word = [], ""
    for ch in text:
        if ch.isalnum() or ch in "_.":
            word += ch
        else:
            if word:
                out.append(word)
                word = ""
            out.append(ch)
    return out + ([word] if word else [])


@st.composite
def mutated_texts(draw):
    if draw(st.integers(min_value=0, max_value=9)) == 0:
        return draw(st.one_of(st.sampled_from(HOSTILE_TEXT), st.text(max_size=60)))
    toks = _tokens(render(draw(trees)))
    for _ in range(draw(st.integers(min_value=1, max_value=4))):
        pos = draw(st.integers(min_value=0, max_value=len(toks)))
        op = draw(st.sampled_from(["insert", "replace", "delete", "wrap"]))
        tok = draw(st.sampled_from(HOSTILE_TOKENS))
        if op == "insert" or not toks:
            toks.insert(pos, tok)
        elif op == "replace":
            toks[min(pos, len(toks) - 1)] = tok
        elif op == "delete":
            del toks[min(pos, len(toks) - 1)]
        else:
            depth = draw(st.sampled_from([2, 50, MAX_DEPTH, 1000]))
            toks = ["("] * depth + toks + [")"] * depth
    return " ".join(toks) if draw(st.booleans()) else "".join(toks)


# ----------------------------------------------------------------------------- checks
_ALLOWED_NAMES = set(EMIT_NAMESPACE) | {"abs", "min", "max", "t", "x", "u"}
_ALLOWED_ATTRS = {"inf", "nan"} | {
    tpl.split("(")[0].removeprefix("math.") for _, _, tpl in FUNCTIONS.values()
}


def _check_tree(e: Expr) -> None:
    """A parsed tree is harmless: its emitted source names only slots and the function table,
    compiles, evaluates to a float or a math error, and has a derivative."""
    assert variables_of(e) <= VARS
    src = emit(e, SLOTS)
    for node in ast.walk(ast.parse(src, mode="eval")):
        if isinstance(node, ast.Name):
            assert node.id in _ALLOWED_NAMES, f"emitted name {node.id!r}"
        elif isinstance(node, ast.Attribute):
            assert isinstance(node.value, ast.Name) and node.value.id == "math"
            assert node.attr in _ALLOWED_ATTRS, f"emitted attribute {node.attr!r}"
        elif isinstance(node, ast.Constant):
            assert isinstance(node.value, int | float) and not isinstance(node.value, bool)
        else:
            assert isinstance(
                node,
                ast.Expression
                | ast.BinOp
                | ast.UnaryOp
                | ast.Call
                | ast.Subscript
                | ast.Load
                | ast.operator
                | ast.unaryop,
            )
    fn = eval(compile(f"lambda t, x, u: {src}", "<emitted>", "eval"), dict(EMIT_NAMESPACE))
    try:
        v = fn(ENV["t"], [ENV["x1_1"], ENV["x1_2"], ENV["x2_1"]], ENV["u1"])
        assert isinstance(v, int | float)
    except MATH_ERRORS:
        pass
    diff(e, "t")


def check_text(text: str) -> None:
    try:
        with bounded():
            e = parse(text, VARS, CONSTS)
            _check_tree(e)
    except ExpressionError as exc:
        assert str(exc) and "\n" not in str(exc)
        COUNTS[("expr.parse", "ExpressionError")] += 1
        event("ExpressionError")
        return
    COUNTS[("expr.parse", "valid")] += 1
    event("valid")


def check_in_scenario(text: str, where: str) -> None:
    data = copy.deepcopy(BASE)
    if where == "psi":
        data["subsystems"][0]["psi"][1] = text
    elif where == "sensitivity":
        data["subsystems"][1]["sensitivity"] = text
    else:
        data.setdefault("constants", {})["fuzzed"] = text
    check_outcome(
        "expression in scenario",
        lambda: scenario_from_dict(data, source="e.toml"),
        "e.toml",
        Scenario,
    )


BASE = shipped_table("example2")


def check_grammar(tree, space: str) -> None:
    text = render(tree, space)
    with bounded():
        e = parse(text, VARS, CONSTS)
        _check_tree(e)
        try:
            want = reference(tree)
        except MATH_ERRORS:
            COUNTS[("expr.grammar", "math error")] += 1
            return
        try:
            got = evaluate(e, ENV)
        except MATH_ERRORS:
            pytest.fail(f"{text!r}: the parsed tree raised, the drawn one gave {want}")
    COUNTS[("expr.grammar", "valid")] += 1
    assert got == want or (math.isnan(got) and math.isnan(want)), text


@FAST
@given(trees, st.sampled_from(["", " ", "  "]))
def test_grammar_expressions_parse_and_agree(tree, space):
    check_grammar(tree, space)


@FAST
@given(mutated_texts())
def test_mutated_expressions(text):
    check_text(text)


@FAST
@given(mutated_texts(), st.sampled_from(["psi", "sensitivity", "constant"]))
def test_expressions_in_scenario(text, where):
    check_in_scenario(text, where)


@pytest.mark.parametrize(
    "text",
    [
        "9**9**9",
        "9^9^9",
        "10**400",
        "2**10000",
        "(" * 100 + "t" + ")" * 100,
        "(" * 1000 + "t" + ")" * 1000,
        "-" * 10_000 + "1",
        "__import__('os')",
        "().__class__",
        "lambda: 1",
        "[t for t in t]",
        "t" + "**t" * 2000,
        "sin(" * 300 + "t" + ")" * 300,
    ],
)
def test_hostile_expressions(text):
    check_text(text)
    check_in_scenario(text, "sensitivity")


@pytest.mark.slow
@SLOW
@given(trees, st.sampled_from(["", " "]))
def test_grammar_expressions_slow(tree, space):
    check_grammar(tree, space)


@pytest.mark.slow
@SLOW
@given(mutated_texts())
def test_mutated_expressions_slow(text):
    check_text(text)


@pytest.mark.slow
@SLOW
@given(mutated_texts(), st.sampled_from(["psi", "sensitivity", "constant"]))
def test_expressions_in_scenario_slow(text, where):
    check_in_scenario(text, where)
