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
