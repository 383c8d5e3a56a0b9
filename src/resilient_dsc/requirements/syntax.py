"""STL formulas as data: a tokenizer and a recursive-descent parser into a frozen AST.

The text is parsed, never executed. Grammar (loosest binding first)::

    formula   := until (("->" | "implies") formula)?
    until     := or ("until" interval? or)?
    or        := and (("or" | "|" | "||") and)*
    and       := unary (("and" | "&" | "&&") unary)*
    unary     := ("not" | "!") unary
               | ("always" | "G") interval? unary
               | ("eventually" | "F") interval? unary
               | "(" formula ")" | "true" | "false" | predicate
    predicate := expr ("<" | "<=" | ">" | ">=") expr
    expr      := term (("+" | "-") term)*          term := factor (("*" | "/") factor)*
    factor    := "-" factor | number | signal | "abs(" expr ")" | "min(" expr "," expr ")"
               | "max(" expr "," expr ")" | "(" expr ")"
    interval  := "[" bound (":" | ",") bound "]"   (seconds; a bound may use T, the horizon)

Signals are the run's 1-based names: ``x{i}_{j}``, ``xhat{i}_{j}``, ``nubar{i}_{j}``,
``Pihat{i}``, ``u{i}``, ``y{i}``, ``phi{i}`` and the time ``t``. Every error is a
:class:`~resilient_dsc.errors.InputError` of one line naming the column.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass

from ..errors import InputError

# ----------------------------------------------------------------------------- AST
Node = object  #: any of the dataclasses below


@dataclass(frozen=True)
class Num:
    value: float


@dataclass(frozen=True)
class Sig:
    name: str
    pos: int  #: 0-based column of the name in the formula text


@dataclass(frozen=True)
class Arith:
    op: str  #: + - * / neg abs min max
    args: tuple


@dataclass(frozen=True)
class Pred:
    op: str  #: < <= > >=
    left: object
    right: object


@dataclass(frozen=True)
class Const:
    value: bool


@dataclass(frozen=True)
class Not:
    arg: object


@dataclass(frozen=True)
class And:
    args: tuple


@dataclass(frozen=True)
class Or:
    args: tuple


@dataclass(frozen=True)
class Implies:
    left: object
    right: object


@dataclass(frozen=True)
class Bound:
    """A time bound in seconds: ``value + t_coef * T`` (T: the run's horizon)."""

    value: float
    t_coef: float = 0.0

    def at(self, T: float) -> float:
        return self.value + self.t_coef * T

    def text(self) -> str:
        if self.t_coef == 0:
            return f"{self.value:g}"
        head = "T" if self.t_coef == 1 else f"{self.t_coef:g}*T"
        if self.value == 0:
            return head
        return f"{head}{'+' if self.value > 0 else '-'}{abs(self.value):g}"


@dataclass(frozen=True)
class Interval:
    lo: Bound
    hi: Bound


@dataclass(frozen=True)
class Temporal:
    op: str  #: always | eventually
    interval: Interval | None  #: None: to the end of the run
    arg: object


@dataclass(frozen=True)
class Until:
    interval: Interval | None
    left: object
    right: object


# ----------------------------------------------------------------------------- tokens
_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<op><=|>=|->|&&|\|\||[<>()\[\]:,+\-*/!&|]))"
)
KEYWORDS = {
    "always": "always",
    "G": "always",
    "eventually": "eventually",
    "F": "eventually",
    "until": "until",
    "U": "until",
    "not": "!",
    "and": "&",
    "or": "|",
    "implies": "->",
    "true": "true",
    "false": "false",
}
FUNCTIONS = ("abs", "min", "max")
_SIGNAL = re.compile(r"^(?:(?:x|xhat|nubar)[1-9]\d*_[1-9]\d*|(?:u|y|phi|Pihat)[1-9]\d*|t)$")
_AFTER_EXPR = ("<", "<=", ">", ">=", "+", "-", "*", "/")  #: "(...)" then these: an expression
#: nesting deeper than this is refused: a level is a prefix operator (``!``, ``always``,
#: ``eventually``, unary ``-``), a parenthesis or a function call (the parser is recursive: a
#: deeper formula would exhaust Python's stack)
MAX_NESTING = 64
SIGNAL_HELP = "signals look like x1_1, xhat1_2, nubar1_2, Pihat1, u1, y1, phi1, t (1-based)"


@dataclass(frozen=True)
class Tok:
    kind: str  #: num | name | op | end
    text: str
    pos: int


class FormulaError(InputError):
    """A formula that does not parse or names an unknown signal; ``pos``: 0-based column."""

    def __init__(self, message: str, pos: int):
        super().__init__(message)
        self.pos = pos


def _fail(text: str, pos: int, msg: str):
    raise FormulaError(f"requirement: {msg} at column {pos + 1} of {text!r}", pos)


def tokenize(text: str) -> list[Tok]:
    out: list[Tok] = []
    k = 0
    while True:
        while k < len(text) and text[k].isspace():
            k += 1
        if k >= len(text):
            out.append(Tok("end", "", k))
            return out
        m = _TOKEN.match(text, k)
        if m is None or m.end() == k:
            _fail(text, k, f"unexpected character {text[k]!r}")
        kind = m.lastgroup
        s = m.group(kind)
        start = m.start(kind)
        if kind == "name" and s in KEYWORDS:
            kind, s = "op", KEYWORDS[s]
        elif kind == "op":
            s = {"&&": "&", "||": "|"}.get(s, s)
        out.append(Tok(kind, s, start))
        k = m.end()


# ----------------------------------------------------------------------------- parser
def _nested(method):
    """A recursive rule of the parser: one level deeper while it runs (MAX_NESTING)."""

    @functools.wraps(method)
    def rule(self, *args):
        self.depth += 1
        try:
            if self.depth > MAX_NESTING:
                self.fail(f"formula nested deeper than {MAX_NESTING} levels")
            return method(self, *args)
        finally:
            self.depth -= 1

    return rule


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks = tokenize(text)
        self.k = 0
        self.depth = 0

    @property
    def tok(self) -> Tok:
        return self.toks[self.k]

    def fail(self, msg: str, tok: Tok | None = None):
        tok = self.tok if tok is None else tok
        what = "the end" if tok.kind == "end" else repr(tok.text)
        _fail(self.text, tok.pos, f"{msg}, found {what}")

    def eat(self, s: str) -> bool:
        if self.tok.kind == "op" and self.tok.text == s:
            self.k += 1
            return True
        return False

    def expect(self, s: str) -> None:
        if not self.eat(s):
            self.fail(f"expected {s!r}")

    # formulas
    def formula(self):
        parts = [self.until()]  # a -> b -> c is a -> (b -> c), read without recursion
        while self.eat("->"):
            parts.append(self.until())
        node = parts[-1]
        for left in reversed(parts[:-1]):
            node = Implies(left, node)
        return node

    def until(self):
        left = self.or_()
        if self.eat("until"):
            iv = self.interval()
            return Until(iv, left, self.or_())
        return left

    def or_(self):
        args = [self.and_()]
        while self.eat("|"):
            args.append(self.and_())
        return args[0] if len(args) == 1 else Or(tuple(args))

    def and_(self):
        args = [self.unary()]
        while self.eat("&"):
            args.append(self.unary())
        return args[0] if len(args) == 1 else And(tuple(args))

    @_nested
    def unary(self):
        t = self.tok
        if self.eat("!"):
            return Not(self.unary())
        for op in ("always", "eventually"):
            if self.eat(op):
                iv = self.interval()
                return Temporal(op, iv, self.unary())
        if self.eat("true"):
            return Const(True)
        if self.eat("false"):
            return Const(False)
        if t.kind == "op" and t.text == "(":  # a sub-formula, or an expression of a predicate
            save = self.k
            self.k += 1
            try:
                inner = self.formula()
                self.expect(")")
            except FormulaError as first:
                self.k = save
                try:
                    return self.predicate()
                except FormulaError as second:  # report the attempt that read further
                    raise first if first.pos >= second.pos else second from None
            if self.tok.kind == "op" and self.tok.text in _AFTER_EXPR:
                self.k = save  # "(a) < b": the parenthesis held an expression
                return self.predicate()
            return inner
        return self.predicate()

    def predicate(self):
        left = self.expr()
        t = self.tok
        if t.kind == "op" and t.text in ("<", "<=", ">", ">="):
            self.k += 1
            return Pred(t.text, left, self.expr())
        self.fail("expected a comparison (<, <=, >, >=) after an expression")

    def interval(self) -> Interval | None:
        if not self.eat("["):
            return None
        start = self.tok
        lo = self.bound()
        if not (self.eat(":") or self.eat(",")):
            self.fail("expected ':' between the bounds of an interval")
        hi = self.bound()
        self.expect("]")
        if lo.t_coef == hi.t_coef and hi.value < lo.value:
            _fail(self.text, start.pos, f"empty interval [{lo.text()}:{hi.text()}]")
        if lo.t_coef == 0 and lo.value < 0:
            _fail(self.text, start.pos, "interval bounds must be >= 0 (future time, seconds)")
        return Interval(lo, hi)

    # bounds: linear in T
    def bound(self) -> Bound:
        b = self.bterm()
        while self.tok.kind == "op" and self.tok.text in ("+", "-"):
            sign = 1.0 if self.tok.text == "+" else -1.0
            self.k += 1
            c = self.bterm()
            b = Bound(b.value + sign * c.value, b.t_coef + sign * c.t_coef)
        return b

    def bterm(self) -> Bound:
        b = self.bfactor()
        while self.tok.kind == "op" and self.tok.text in ("*", "/"):
            op = self.tok
            self.k += 1
            c = self.bfactor()
            if op.text == "*" and (b.t_coef == 0 or c.t_coef == 0):
                s, o = (b, c) if c.t_coef == 0 else (c, b)
                b = Bound(s.value * o.value, s.t_coef * o.value)
            elif op.text == "/" and c.t_coef == 0 and c.value != 0:
                b = Bound(b.value / c.value, b.t_coef / c.value)
            else:
                _fail(self.text, op.pos, "a time bound must be linear in T (a + b*T)")
        return b

    @_nested
    def bfactor(self) -> Bound:
        t = self.tok
        if self.eat("-"):
            b = self.bfactor()
            return Bound(-b.value, -b.t_coef)
        if self.eat("("):
            b = self.bound()
            self.expect(")")
            return b
        if t.kind == "num":
            self.k += 1
            return Bound(float(t.text))
        if t.kind == "name" and t.text == "T":
            self.k += 1
            return Bound(0.0, 1.0)
        if t.kind == "name" and t.text == "inf":
            self.k += 1
            return Bound(math.inf)
        self.fail("expected a time bound (seconds, or T for the horizon)")

    # arithmetic
    def expr(self):
        a = self.term()
        while self.tok.kind == "op" and self.tok.text in ("+", "-"):
            op = self.tok.text
            self.k += 1
            a = Arith(op, (a, self.term()))
        return a

    def term(self):
        a = self.factor()
        while self.tok.kind == "op" and self.tok.text in ("*", "/"):
            op = self.tok.text
            self.k += 1
            a = Arith(op, (a, self.factor()))
        return a

    @_nested
    def factor(self):
        t = self.tok
        if self.eat("-"):
            return Arith("neg", (self.factor(),))
        if self.eat("("):
            a = self.expr()
            self.expect(")")
            return a
        if t.kind == "num":
            self.k += 1
            return Num(float(t.text))
        if t.kind == "name":
            self.k += 1
            if t.text in FUNCTIONS:
                self.expect("(")
                args = [self.expr()]
                while self.eat(","):
                    args.append(self.expr())
                self.expect(")")
                want = 1 if t.text == "abs" else 2
                if len(args) != want:
                    _fail(self.text, t.pos, f"{t.text}() takes {want} argument(s), got {len(args)}")
                return Arith(t.text, tuple(args))
            if t.text == "T":
                _fail(self.text, t.pos, "T (the horizon) may appear only in a time bound")
            if not _SIGNAL.match(t.text):
                _fail(self.text, t.pos, f"unknown signal {t.text!r} ({SIGNAL_HELP})")
            return Sig(t.text, t.pos)
        self.fail("expected a number, a signal or '('")


def parse(text: str):
    """The AST of an STL formula (raises InputError naming the column)."""
    if not isinstance(text, str) or not text.strip():
        raise InputError("requirement: empty formula; e.g. always[T-5:T](abs(x1_1) < 0.05)")
    if "\n" in text or len(text) > 10_000:
        raise InputError("requirement: a formula is one line of at most 10,000 characters")
    p = _Parser(text)
    try:
        node = p.formula()
    except RecursionError:  # a last guard: MAX_NESTING keeps the stack well within Python's
        raise InputError(f"requirement: formula nested too deeply: {text[:60]!r}...") from None
    if p.tok.kind != "end":
        p.fail("unexpected text after the formula")
    return node


def signals_of(node) -> dict[str, int]:
    """The signal names a formula reads, with the column of their first use."""
    out: dict[str, int] = {}

    def walk(n):
        if isinstance(n, Sig):
            out.setdefault(n.name, n.pos)
        for child in _children(n):
            walk(child)

    walk(node)
    return out


def _children(n) -> tuple:
    if isinstance(n, Arith | And | Or):
        return n.args
    if isinstance(n, Pred | Implies | Until):
        return (n.left, n.right)
    if isinstance(n, Not | Temporal):
        return (n.arg,)
    return ()


def uses_horizon(node) -> bool:
    """Some bound of the formula is written with T."""
    found = False

    def walk(n):
        nonlocal found
        iv = getattr(n, "interval", None)
        if iv is not None and (iv.lo.t_coef or iv.hi.t_coef):
            found = True
        for child in _children(n):
            walk(child)

    walk(node)
    return found
