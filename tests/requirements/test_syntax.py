"""Formulas are parsed, never executed; a bad one is one line naming the column."""

from __future__ import annotations

import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.requirements import parse_requirement
from resilient_dsc.requirements.syntax import (
    And,
    Implies,
    Not,
    Pred,
    Temporal,
    Until,
)


def test_precedence_and_keywords():
    r = parse_requirement("G[0:2] x1_1 < 1 and not F(u1 > 2) -> (y1 > 0) until[0, T] phi1 > 0")
    assert isinstance(r.node, Implies)
    left = r.node.left
    assert isinstance(left, And) and isinstance(left.args[0], Temporal)
    assert isinstance(left.args[1], Not) and left.args[1].arg.op == "eventually"
    right = r.node.right
    assert isinstance(right, Until) and right.interval.hi.text() == "T"
    assert r.signals == ("x1_1", "u1", "y1", "phi1")


def test_parenthesised_expressions_and_formulas():
    a = parse_requirement("(x1_1 + 1) * 2 < 3")
    assert isinstance(a.node, Pred) and a.node.op == "<"
    b = parse_requirement("(abs(x1_1) < 2) and (min(u1, u2) >= -1)")
    assert isinstance(b.node, And)
    c = parse_requirement("always[T-5:T](abs(xhat2_1 - x2_1) <= 0.1 or Pihat3 > 0)")
    iv = c.node.interval
    assert (iv.lo.value, iv.lo.t_coef, iv.hi.value, iv.hi.t_coef) == (-5.0, 1.0, 0.0, 1.0)
    assert c.node.interval.lo.at(20.0) == 15.0


@pytest.mark.parametrize(
    "text, column, words",
    [
        ("always[0:2](abs(x1_1) < 0.5", 28, "expected ')'"),
        ("always(abs(q1) < 2)", 12, "unknown signal 'q1'"),
        ("always(abs(x0_1) < 2)", 12, "unknown signal 'x0_1'"),
        ("x1_1 <", 7, "expected a number"),
        ("always[2:1](x1_1 < 1)", 8, "empty interval"),
        ("x1_1 < 1 x1_2", 10, "unexpected text"),
        ("x1_1 < T", 8, "T (the horizon) may appear only in a time bound"),
        ("always[0:T*T](x1_1 < 1)", 11, "linear in T"),
        ("__import__('os').system('x') < 1", 12, "unexpected character"),
        ("__import__ < 1", 1, "unknown signal '__import__'"),
        ("x1_1 < 1; u1 > 2", 9, "unexpected character"),
        ("abs(x1_1, u1) < 1", 1, "abs() takes 1"),
    ],
)
def test_bad_formulas_name_the_column(text, column, words):
    with pytest.raises(InputError) as err:
        parse_requirement(text)
    msg = str(err.value)
    assert "\n" not in msg and words in msg and f"column {column} " in msg, msg


def test_empty_and_multiline_refused():
    with pytest.raises(InputError, match="empty formula"):
        parse_requirement("  ")
    with pytest.raises(InputError, match="one line"):
        parse_requirement("x1_1 < 1\nand u1 < 2")


#: formulas nested n levels deep, one per kind of nesting
DEEP = {
    "parentheses": lambda n: "(" * n + "x1_1 < 1" + ")" * n,
    "negations": lambda n: "!" * n + "(x1_1 < 1)",
    "temporal operators": lambda n: "always[0:1](" * n + "x1_1 < 1" + ")" * n,
    "minus signs": lambda n: "-" * n + "x1_1 < 1",
    "function calls": lambda n: "abs(" * n + "x1_1" + ")" * n + " < 1",
    "time bounds": lambda n: "always[" + "(" * n + "1" + ")" * n + ":2](x1_1 < 1)",
}


@pytest.mark.parametrize("kind", sorted(DEEP))
def test_nesting_is_bounded_with_a_one_line_error_not_a_stack_overflow(kind):
    """25 levels parse (``always[0:1](...)`` is two: the operator and the parenthesis); 500
    levels (inside the 10,000 characters) are refused naming the limit, where the recursive
    parser would otherwise end in a RecursionError."""
    from resilient_dsc.requirements.syntax import MAX_NESTING

    parse_requirement(DEEP[kind](25))
    deep = DEEP[kind](500)
    assert len(deep) <= 10_000
    with pytest.raises(InputError, match=f"nested deeper than {MAX_NESTING} levels") as err:
        parse_requirement(deep)
    assert "\n" not in str(err.value)


def test_implication_chains_do_not_nest():
    chain = parse_requirement(" -> ".join(["x1_1 < 1"] * 800)).node  # 9,596 characters
    depth = 0
    while isinstance(chain, Implies):  # right-associative: a -> (b -> (c -> ...))
        assert isinstance(chain.left, Pred)
        chain, depth = chain.right, depth + 1
    assert depth == 799 and isinstance(chain, Pred)
