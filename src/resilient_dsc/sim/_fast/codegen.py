"""Plant psi_{i,j} and phi_i(t) as *programs* read by one compiled evaluator (no per-plant compile).

Every expression tree of the scenario (from :mod:`resilient_dsc.scenarios.expr`, never user
text) is *canonicalised*: its numbers become parameter slots ``_p0, _p1, ...`` (exponents of
``**`` stay literal, so ``x**2`` is still evaluated as ``x*x``), its own first state
becomes ``_o1``, its other own states ``x_{i,m}`` are addressed *relative to the output*
``x_{i,j}`` (slot ``_r{m-j}``, so ``a*x_{i,j}`` has one shape for every j), its own input
``_u`` and the first states of other subsystems ``_f0, _f1, ...`` in order of first
appearance. Expressions with the same canonical form share one *program* (postfix opcodes,
see :data:`OPCODES`) and one group of members, each with an output index, its subsystem, its
state offset, the indices of its foreign first states (an *index table*) and its numbers (a
*parameter table*). The evaluator (``plant_eval_src.py``) is plant-independent source, compiled
once with the integrators, so a new plant, a new expression shape or a changed number never
recompiles anything: the plant is data.

So the interconnection is evaluated sparsely — each psi touches only the ``x_{l,1}`` it names,
no N x N matrix exists — and a ring of 10^4 identical pendulums is one program and one table.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ...model.plant import Plant
from ...scenarios.expr import Binary, Call, Expr, Num, Unary, Var, evaluate

_STATE = re.compile(r"^x(\d+)_(\d+)$")


#: opcodes of a program: loads push one value (their argument: a relative state offset, a
#: foreign slot or a parameter slot), operators pop their operands and push the result;
#: ``sqr/cube/quart`` are ``**`` with a literal exponent 2, 3, 4 (``x*x``, ``x*x*x``,
#: ``(x*x)*(x*x)``), ``pow`` any other (real power: NaN for a negative base and a fractional
#: exponent). The evaluator in ``plant_eval_src.py`` uses the same numbers.
OPCODES: dict[str, int] = {
    "t": 0,
    "_u": 1,
    "_o1": 2,
    "rel": 3,
    "foreign": 4,
    "param": 5,
    "+": 10,
    "-": 11,
    "*": 12,
    "/": 13,
    "pow": 14,
    "sqr": 15,
    "cube": 16,
    "quart": 17,
    "neg": 18,
    "sin": 20,
    "cos": 21,
    "tan": 22,
    "exp": 23,
    "log": 24,
    "ln": 24,
    "sqrt": 25,
    "abs": 26,
    "tanh": 27,
    "sinh": 28,
    "cosh": 29,
    "atan": 30,
    "atan2": 31,
    "min": 32,
    "max": 33,
    "sign": 34,
}
_LITERAL_POWERS = {2.0: "sqr", 3.0: "cube", 4.0: "quart"}


@dataclass
class ShapeGroup:
    """Members sharing one canonical expression: its program, their index and parameter tables."""

    program: tuple[int, ...]  #: flat (opcode, argument) pairs, postfix order
    depth: int  #: stack slots the program needs
    n_foreign: int
    n_params: int
    ints: list[list[int]] = field(default_factory=list)  #: per member: out, sub, base, f...
    floats: list[list[float]] = field(default_factory=list)  #: per member: parameters


def program(tree: Expr) -> tuple[tuple[int, ...], int]:
    """Postfix program ``(opcode, argument)*`` of a canonical tree and its stack depth.

    Operands are pushed left to right, so the evaluator performs the reference path's
    operations in the same order (:func:`~resilient_dsc.scenarios.expr.evaluate`).
    """
    code: list[int] = []
    depth = 0
    top = 0

    def push(op: str, arg: int = 0) -> None:
        nonlocal depth, top
        code.extend((OPCODES[op], arg))
        top += 1
        depth = max(depth, top)

    def apply(op: str, arity: int) -> None:
        nonlocal top
        code.extend((OPCODES[op], 0))
        top -= arity - 1

    def walk(e: Expr) -> None:
        if isinstance(e, Var):
            name = e.name
            if name in ("t", "_u", "_o1"):
                push(name)
            elif name.startswith("_r"):
                push("rel", -int(name[3:]) if name[2] == "m" else int(name[2:]))
            elif name.startswith("_f"):
                push("foreign", int(name[2:]))
            elif name.startswith("_p"):
                push("param", int(name[2:]))
            else:
                raise ValueError(f"unexpected slot {name!r} in a canonical expression")
        elif isinstance(e, Num):
            raise ValueError("a canonical expression holds numbers only as parameters")
        elif isinstance(e, Unary):
            walk(e.operand)
            if e.op == "-":
                apply("neg", 1)
        elif isinstance(e, Binary):
            if e.op == "**" and isinstance(e.right, Num):  # literal 1..4 (see _Canon)
                walk(e.left)
                if e.right.value != 1.0:
                    apply(_LITERAL_POWERS[e.right.value], 1)
                return
            walk(e.left)
            walk(e.right)
            apply("pow" if e.op == "**" else e.op, 2)
        elif isinstance(e, Call):
            for a in e.args:
                walk(a)
            apply(e.func, len(e.args))
        else:
            raise TypeError(f"unknown expression node {e!r}")

    walk(tree)
    return tuple(code), depth


class _Canon:
    """Rewrite one tree into slots; collects parameters and foreign first states."""

    def __init__(self, i: int, offsets: tuple[int, ...], j: int = 1):
        self.i, self.offsets, self.j = i, offsets, j
        self.params: list[float] = []
        self.foreign: list[int] = []  # plant-state indices of foreign x_{l,1}
        self._const: dict[int, bool] = {}  # id(node) -> has no variables

    def _constant(self, e: Expr) -> bool:
        """Whether ``e`` has no variables; one bottom-up pass fills the memo for the tree."""
        c = self._const.get(id(e))
        if c is None:
            if isinstance(e, Num):
                c = True
            elif isinstance(e, Var):
                c = False
            elif isinstance(e, Unary):
                c = self._constant(e.operand)
            elif isinstance(e, Binary):
                c = self._constant(e.left) & self._constant(e.right)
            else:
                c = all([self._constant(a) for a in e.args])
            self._const[id(e)] = c
        return c

    def __call__(self, e: Expr) -> Expr:
        if not isinstance(e, Num) and self._constant(e):
            # a constant subtree such as (g/l_m): folded here with the same IEEE double
            # arithmetic the reference path does at run time, then lifted as one parameter
            e = Num(evaluate(e, {}))
        if isinstance(e, Num):
            self.params.append(e.value)
            return Var(f"_p{len(self.params) - 1}")
        if isinstance(e, Var):
            return Var(self._var(e.name))
        if isinstance(e, Unary):
            return Unary(e.op, self(e.operand))
        if isinstance(e, Binary):
            if e.op == "**" and self._constant(e.right):
                k = evaluate(e.right, {})
                if k == 1.0 or k in _LITERAL_POWERS:
                    # a literal exponent: x**2 evaluated as x*x (one program per exponent)
                    return Binary(e.op, self(e.left), Num(k))
            return Binary(e.op, self(e.left), self(e.right))
        if isinstance(e, Call):
            return Call(e.func, tuple(self(a) for a in e.args))
        raise TypeError(f"unknown expression node {e!r}")

    def _var(self, name: str) -> str:
        if name == "t":
            return "t"
        if name.startswith("u"):
            return "_u"  # psi may use only its own input (checked by the schema)
        m = _STATE.match(name)
        if m is None:
            raise ValueError(f"unexpected variable {name!r} in a plant expression")
        l, j = int(m.group(1)), int(m.group(2))
        if l == self.i:
            return "_o1" if j == 1 else f"_r{j - self.j}".replace("-", "m")
        k = self.offsets[l - 1]  # a foreign first state x_{l,1}
        if k not in self.foreign:
            self.foreign.append(k)
        return f"_f{self.foreign.index(k)}"


def psi_groups(plant: Plant) -> list[ShapeGroup]:
    """Group every psi_{i,j} of ``plant`` by canonical shape (order of first appearance)."""
    off = plant.offsets
    groups: dict[tuple[int, ...], ShapeGroup] = {}
    for i, s in enumerate(plant.subsystems, 1):
        for j, e in enumerate(s.psi):
            c = _Canon(i, off, j + 1)
            code, depth = program(c(e))
            g = groups.get(code)
            if g is None:
                g = groups[code] = ShapeGroup(code, depth, len(c.foreign), len(c.params))
            g.ints.append([off[i - 1] + j, i - 1, off[i - 1], *c.foreign])
            g.floats.append(c.params)
    return list(groups.values())


def phi_groups(plant: Plant) -> list[ShapeGroup]:
    """Group every phi_i(t) of ``plant`` by canonical shape."""
    groups: dict[tuple[int, ...], ShapeGroup] = {}
    off = plant.offsets  # a property computing a cumsum: once, not per subsystem
    for i, s in enumerate(plant.subsystems, 1):
        c = _Canon(i, off)
        code, depth = program(c(s.sensitivity))
        g = groups.get(code)
        if g is None:
            g = groups[code] = ShapeGroup(code, depth, 0, len(c.params))
        g.ints.append([i - 1])
        g.floats.append(c.params)
    return list(groups.values())


#: columns of ``PlantTables.meta``: members, member-table offset and stride in ``it``,
#: parameter offset and count in ``ft``, program offset and length (pairs) in ``it``, depth
META_COLUMNS = ("members", "io", "stride", "fo", "n_params", "po", "n_ops", "depth")


@dataclass(frozen=True)
class PlantTables:
    """Flat tables the evaluator reads: ``it`` ints (programs, then member tables), ``ft``
    floats (parameters), ``meta`` (groups, 8): see :data:`META_COLUMNS`."""

    it: np.ndarray
    ft: np.ndarray
    meta: np.ndarray

    @property
    def stack_size(self) -> int:
        """Stack slots for every member of the largest group at once (the evaluator's
        scratch, ``System.stack``)."""
        return int((self.meta[:, 0] * self.meta[:, 7]).max()) if self.meta.shape[0] else 1


def tables(groups: list[ShapeGroup]) -> PlantTables:
    ints: list[int] = []
    prog_at = []
    for g in groups:
        prog_at.append(len(ints))
        ints.extend(g.program)
    floats, meta = [], []
    for g, po in zip(groups, prog_at, strict=True):
        stride = len(g.ints[0])
        meta.append((len(g.ints), len(ints), stride, len(floats), g.n_params, po))
        meta[-1] += (len(g.program) // 2, max(g.depth, 1))
        for row in g.ints:
            ints.extend(row)
        for row in g.floats:
            floats.extend(row)
    return PlantTables(
        np.asarray(ints if ints else [0], dtype=np.int64),
        np.asarray(floats if floats else [0.0], dtype=np.float64),
        np.asarray(meta, dtype=np.int64).reshape(-1, len(META_COLUMNS)),
    )
