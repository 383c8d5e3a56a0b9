"""Safe expression compiler for scenario files.

A scenario's ``psi`` and ``sensitivity`` strings are *data*. They are parsed with Python's
:mod:`ast` (``mode="eval"``, which only builds a syntax tree and runs nothing), then every node
is checked against a whitelist and copied into this module's own small tree (:class:`Num`,
:class:`Var`, :class:`Unary`, :class:`Binary`, :class:`Call`). Everything downstream works on
that tree only:

* :func:`evaluate` interprets it (slow, for checks);
* :func:`emit` writes Python source from it. The emitter never copies user text: variable
  names are replaced by caller-chosen slot expressions, numbers are written with ``repr`` of
  a ``float``, functions come from the fixed table :data:`FUNCTIONS`. The generated source is
  what the reference path runs and what the compiled path hands to Numba;
* :func:`diff` differentiates it symbolically (``dphi/dt`` for the observer analysis, A3).

Grammar accepted: numbers, ``+ - * / **`` (``^`` also means power), unary ``+ -``,
parentheses, names (variables and constants given by the caller) and calls of
``sin cos tan exp log ln sqrt abs tanh sinh cosh atan atan2 min max sign``.
Anything else (attribute, subscript, lambda, comparison, keyword argument, string, unknown
name or function) raises :class:`ExpressionError`.
"""

from __future__ import annotations

import ast
import io
import math
import tokenize
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass

MAX_LENGTH = 10_000  #: characters; a longer expression is refused before parsing
MAX_DEPTH = 200  #: tree depth; deeper nesting is refused (protects the recursion below)


class ExpressionError(ValueError):
    """An expression that is not in the accepted grammar; the message says what and where."""


# --------------------------------------------------------------------------- tree
@dataclass(frozen=True)
class Num:
    value: float


@dataclass(frozen=True)
class Var:
    name: str


@dataclass(frozen=True)
class Unary:
    op: str  # "-" or "+"
    operand: Expr


@dataclass(frozen=True)
class Binary:
    op: str  # one of + - * / **
    left: Expr
    right: Expr


@dataclass(frozen=True)
class Call:
    func: str  # key of FUNCTIONS
    args: tuple[Expr, ...]


Expr = Num | Var | Unary | Binary | Call


def _sign(v: float) -> float:
    # not (v > 0) - (v < 0): NumPy refuses to subtract its booleans (t is a NumPy float)
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0


def _pow(a: float, b: float) -> float:
    """Real power; NaN (not a complex number) for a negative base and fractional exponent."""
    try:
        return math.pow(a, b)
    except ValueError:  # negative base, fractional exponent (or 0 ** negative)
        return math.inf if a == 0 else math.nan
    except OverflowError:
        return math.inf


#: name -> (arity, python implementation, source template used by :func:`emit`)
FUNCTIONS: dict[str, tuple[int, Callable[..., float], str]] = {
    "sin": (1, math.sin, "math.sin({0})"),
    "cos": (1, math.cos, "math.cos({0})"),
    "tan": (1, math.tan, "math.tan({0})"),
    "exp": (1, math.exp, "math.exp({0})"),
    "log": (1, math.log, "math.log({0})"),
    "ln": (1, math.log, "math.log({0})"),
    "sqrt": (1, math.sqrt, "math.sqrt({0})"),
    "abs": (1, abs, "abs({0})"),
    "tanh": (1, math.tanh, "math.tanh({0})"),
    "sinh": (1, math.sinh, "math.sinh({0})"),
    "cosh": (1, math.cosh, "math.cosh({0})"),
    "atan": (1, math.atan, "math.atan({0})"),
    "atan2": (2, math.atan2, "math.atan2({0}, {1})"),
    "min": (2, min, "min({0}, {1})"),
    "max": (2, max, "max({0}, {1})"),
    "sign": (1, _sign, "_sign({0})"),
}

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_UNOPS = {ast.USub: "-", ast.UAdd: "+"}


# --------------------------------------------------------------------------- parse
def parse(
    text: str,
    variables: frozenset[str] | set[str] = frozenset(),
    constants: Mapping[str, float] | None = None,
    *,
    hint: Callable[[str], str | None] | None = None,
) -> Expr:
    """Parse ``text`` into the safe tree.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"0.7*sin(x1_1**2)*x2_1 + 0.3*x1_1"``.
    variables : set of str
        Names allowed as free variables (kept as :class:`Var`).
    constants : mapping str -> float
        Names replaced by their numeric value (:class:`Num`).
    hint : callable, optional
        ``hint(name)`` may return an explanation for a refused name (e.g. "x1_2 is another
        subsystem's state; only first states x{l}_1 may be shared").

    Raises
    ------
    ExpressionError
        For anything outside the grammar; nothing in ``text`` is executed.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expected an expression string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    if not text.strip():
        raise ExpressionError("empty expression")
    constants = dict(constants or {})
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal": the error says it
            warnings.simplefilter("ignore")
            tree = ast.parse(_caret_to_power(text.strip()), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"syntax error at column {exc.offset}: {text.strip()!r}") from None
    except (ValueError, RecursionError, MemoryError):
        raise ExpressionError("expression cannot be parsed") from None
    return _convert(tree.body, set(variables), constants, hint, 0)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 30 else f"{text[:12]}...({len(text)} digits)"


def _caret_to_power(text: str) -> str:
    """Rewrite the ``^`` operator token as ``**`` so it binds as power (``x^2 + 1``).

    Python's ``^`` is XOR with a lower precedence than ``+``; rewriting the token (with
    :mod:`tokenize`, so nothing but operator tokens is touched) gives the precedence users
    mean. Tokenizing runs nothing.
    """
    if "^" not in text:
        return text
    try:
        tokens = list(tokenize.generate_tokens(io.StringIO(text).readline))
    except (tokenize.TokenError, SyntaxError, IndentationError):
        return text  # ast.parse reports the syntax error
    out = [
        (tokenize.OP, "**") if tok.type == tokenize.OP and tok.string == "^" else tok[:2]
        for tok in tokens
    ]
    return tokenize.untokenize(out).strip()


def _convert(node: ast.AST, variables, constants, hint, depth: int) -> Expr:
    if depth > MAX_DEPTH:
        raise ExpressionError(f"expression nested deeper than {MAX_DEPTH}")
    rec = lambda n: _convert(n, variables, constants, hint, depth + 1)  # noqa: E731
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise ExpressionError(f"only numbers are allowed as literals, not {node.value!r}")
        try:
            value = float(node.value)
        except OverflowError:  # an integer literal beyond the float range
            value = math.inf
        if not math.isfinite(value):
            raise ExpressionError(f"the number {_short(node.value)} is not finite as a float")
        return Num(value)
    if isinstance(node, ast.Name):
        name = node.id
        if name in variables:
            return Var(name)
        if name in constants:
            return Num(float(constants[name]))
        if name in FUNCTIONS:
            raise ExpressionError(f"function {name!r} must be called, e.g. {name}(x)")
        extra = hint(name) if hint else None
        allowed = sorted(variables) + sorted(constants)
        raise ExpressionError(
            extra or f"unknown name {name!r} (allowed here: {', '.join(allowed) or 'none'})"
        )
    if isinstance(node, ast.BinOp):
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise ExpressionError(f"operator {type(node.op).__name__} is not allowed")
        return Binary(op, rec(node.left), rec(node.right))
    if isinstance(node, ast.UnaryOp):
        op = _UNOPS.get(type(node.op))
        if op is None:
            raise ExpressionError(f"unary operator {type(node.op).__name__} is not allowed")
        return Unary(op, rec(node.operand))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            raise ExpressionError("only calls of the whitelisted functions by name are allowed")
        fname = node.func.id
        if fname not in FUNCTIONS:
            raise ExpressionError(
                f"function {fname!r} is not allowed (allowed: {', '.join(sorted(FUNCTIONS))})"
            )
        if node.keywords:
            raise ExpressionError(f"{fname}() takes no keyword arguments")
        arity = FUNCTIONS[fname][0]
        if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"{fname}() takes {arity} argument(s), got {len(node.args)}")
        return Call(fname, tuple(rec(a) for a in node.args))
    what = {
        ast.Attribute: "attribute access",
        ast.Subscript: "subscripts",
        ast.Lambda: "lambda",
        ast.Compare: "comparisons",
        ast.BoolOp: "boolean operators",
        ast.IfExp: "conditional expressions",
        ast.List: "lists",
        ast.Tuple: "tuples",
        ast.Dict: "dicts",
        ast.Set: "sets",
        ast.ListComp: "comprehensions",
        ast.GeneratorExp: "generators",
        ast.NamedExpr: "assignment expressions",
        ast.JoinedStr: "f-strings",
    }.get(type(node), type(node).__name__)
    raise ExpressionError(f"{what} not allowed in expressions")


# --------------------------------------------------------------------------- queries
def variables_of(expr: Expr) -> set[str]:
    """Names of the free variables in ``expr``."""
    if isinstance(expr, Var):
        return {expr.name}
    if isinstance(expr, Num):
        return set()
    if isinstance(expr, Unary):
        return variables_of(expr.operand)
    if isinstance(expr, Binary):
        return variables_of(expr.left) | variables_of(expr.right)
    return set().union(*(variables_of(a) for a in expr.args))


def evaluate(expr: Expr, env: Mapping[str, float]) -> float:
    """Interpret ``expr`` with variable values from ``env`` (slow; for checks and tests)."""
    if isinstance(expr, Num):
        return expr.value
    if isinstance(expr, Var):
        return float(env[expr.name])
    if isinstance(expr, Unary):
        v = evaluate(expr.operand, env)
        return -v if expr.op == "-" else v
    if isinstance(expr, Binary):
        a, b = evaluate(expr.left, env), evaluate(expr.right, env)
        if expr.op == "+":
            return a + b
        if expr.op == "-":
            return a - b
        if expr.op == "*":
            return a * b
        if expr.op == "/":
            if b != 0:
                return a / b
            # IEEE division by a signed zero: the sign of inf is sign(a) sign(b), as compiled
            return math.copysign(math.inf, a) * math.copysign(1.0, b) if a != 0 else math.nan
        return _pow(a, b)
    return float(FUNCTIONS[expr.func][1](*(evaluate(a, env) for a in expr.args)))


# --------------------------------------------------------------------------- emit
def emit(expr: Expr, slots: Mapping[str, str]) -> str:
    """Python source for ``expr`` with each variable replaced by ``slots[name]``.

    The result only contains: numbers (``repr(float)``), the caller's slot strings, operators,
    parentheses and the templates of :data:`FUNCTIONS`; it needs ``math``, ``_sign`` and
    ``_pow`` in its namespace (see :data:`EMIT_NAMESPACE`).
    """
    if isinstance(expr, Num):
        v = expr.value  # folded constants may be non-finite (e.g. 10**400 in a derivative)
        if math.isfinite(v):
            return f"({v!r})"
        return "(math.nan)" if math.isnan(v) else "(math.inf)" if v > 0 else "(-math.inf)"
    if isinstance(expr, Var):
        return slots[expr.name]
    if isinstance(expr, Unary):
        return f"({expr.op}{emit(expr.operand, slots)})"
    if isinstance(expr, Binary):
        left, right = emit(expr.left, slots), emit(expr.right, slots)
        if expr.op == "**":
            if isinstance(expr.right, Num) and expr.right.value in (2.0, 3.0, 4.0):
                k = int(expr.right.value)
                return "(" + "*".join([left] * k) + ")" if k <= 2 else f"({left}**{k})"
            if isinstance(expr.right, Num) and expr.right.value == 1.0:
                return left
            return f"_pow({left}, {right})"
        if expr.op == "/":
            return f"({left} / {right})"
        return f"({left} {expr.op} {right})"
    template = FUNCTIONS[expr.func][2]
    return template.format(*(emit(a, slots) for a in expr.args))


#: names the emitted source may use
EMIT_NAMESPACE: dict[str, object] = {"math": math, "_sign": _sign, "_pow": _pow}


# --------------------------------------------------------------------------- simplify / diff
def _num(v: float) -> Num:
    return Num(float(v))


def simplify(expr: Expr) -> Expr:
    """Constant folding and removal of 0/1 identities (keeps the tree small after :func:`diff`)."""
    if isinstance(expr, Num | Var):
        return expr
    if isinstance(expr, Unary):
        a = simplify(expr.operand)
        if expr.op == "+":
            return a
        if isinstance(a, Num):
            return _num(-a.value)
        if isinstance(a, Unary) and a.op == "-":
            return a.operand
        return Unary("-", a)
    if isinstance(expr, Binary):
        a, b = simplify(expr.left), simplify(expr.right)
        an = a.value if isinstance(a, Num) else None
        bn = b.value if isinstance(b, Num) else None
        if an is not None and bn is not None:
            try:
                return _num(evaluate(Binary(expr.op, a, b), {}))
            except (ValueError, ZeroDivisionError, OverflowError):
                return Binary(expr.op, a, b)
        op = expr.op
        if op == "+":
            if an == 0:
                return b
            if bn == 0:
                return a
        elif op == "-":
            if bn == 0:
                return a
            if an == 0:
                return simplify(Unary("-", b))
        elif op == "*":
            if an == 0 or bn == 0:
                return _num(0.0)
            if an == 1:
                return b
            if bn == 1:
                return a
        elif op == "/":
            if an == 0:
                return _num(0.0)
            if bn == 1:
                return a
        elif op == "**":
            if bn == 0:
                return _num(1.0)
            if bn == 1:
                return a
        return Binary(op, a, b)
    args = tuple(simplify(x) for x in expr.args)
    if all(isinstance(x, Num) for x in args):
        try:
            return _num(evaluate(Call(expr.func, args), {}))
        except (ValueError, ZeroDivisionError, OverflowError):
            pass
    return Call(expr.func, args)


def diff(expr: Expr, var: str) -> Expr:
    """Symbolic derivative d expr / d var (simplified).

    ``abs``, ``sign``, ``min``, ``max`` are differentiated almost everywhere (``sign`` has
    derivative 0, ``abs`` gives ``sign(a) a'``, ``min``/``max`` pick the active branch).
    """
    return simplify(_diff(expr, var))


def _diff(e: Expr, v: str) -> Expr:
    zero, one = Num(0.0), Num(1.0)
    if isinstance(e, Num):
        return zero
    if isinstance(e, Var):
        return one if e.name == v else zero
    if isinstance(e, Unary):
        d = _diff(e.operand, v)
        return Unary("-", d) if e.op == "-" else d
    if isinstance(e, Binary):
        a, b = e.left, e.right
        da, db = _diff(a, v), _diff(b, v)
        if e.op in "+-":
            return Binary(e.op, da, db)
        if e.op == "*":
            return Binary("+", Binary("*", da, b), Binary("*", a, db))
        if e.op == "/":
            return Binary(
                "/", Binary("-", Binary("*", da, b), Binary("*", a, db)), Binary("**", b, Num(2.0))
            )
        # power
        if v not in variables_of(b):  # a**c: c a**(c-1) a'
            return Binary("*", Binary("*", b, Binary("**", a, Binary("-", b, one))), da)
        # general: a**b (b' ln a + b a'/a)
        return Binary(
            "*",
            e,
            Binary("+", Binary("*", db, Call("log", (a,))), Binary("/", Binary("*", b, da), a)),
        )
    f, args = e.func, e.args
    a = args[0]
    da = _diff(a, v)
    chain = {
        "sin": lambda: Call("cos", (a,)),
        "cos": lambda: Unary("-", Call("sin", (a,))),
        "tan": lambda: Binary("+", one, Binary("**", Call("tan", (a,)), Num(2.0))),
        "exp": lambda: Call("exp", (a,)),
        "log": lambda: Binary("/", one, a),
        "ln": lambda: Binary("/", one, a),
        "sqrt": lambda: Binary("/", Num(0.5), Call("sqrt", (a,))),
        "abs": lambda: Call("sign", (a,)),
        "tanh": lambda: Binary("-", one, Binary("**", Call("tanh", (a,)), Num(2.0))),
        "sinh": lambda: Call("cosh", (a,)),
        "cosh": lambda: Call("sinh", (a,)),
        "atan": lambda: Binary("/", one, Binary("+", one, Binary("**", a, Num(2.0)))),
        "sign": lambda: zero,
    }
    if f in chain:
        return Binary("*", chain[f](), da)
    b = args[1]
    db = _diff(b, v)
    if f == "atan2":  # d atan2(a, b) = (b a' - a b') / (a^2 + b^2)
        return Binary(
            "/",
            Binary("-", Binary("*", b, da), Binary("*", a, db)),
            Binary("+", Binary("**", a, Num(2.0)), Binary("**", b, Num(2.0))),
        )
    # min/max: derivative of the active argument, written with sign() so it stays an Expr
    # min(a,b) = (a+b-|a-b|)/2, max(a,b) = (a+b+|a-b|)/2
    s = Call("sign", (Binary("-", a, b),))
    half = Num(0.5)
    plus = Binary("+", da, db)
    corr = Binary("*", s, Binary("-", da, db))
    return Binary("*", half, Binary("-" if f == "min" else "+", plus, corr))
