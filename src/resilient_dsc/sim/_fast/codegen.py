"""Plant psi_{i,j} and phi_i(t) as *programs* read by one compiled evaluator (no per-plant compile).

Every expression tree of the scenario (from :mod:`resilient_dsc.expr`, never user
text) is *canonicalised*: its numbers become parameter slots ``_p0, _p1, ...`` (exponents of
``**`` stay literal, so ``x**2`` is still evaluated as ``x*x``), its own first state
becomes ``_o1``, its other own states ``x_{i,m}`` are addressed *relative to the output*
``x_{i,j}`` (slot ``_r{m-j}``, so ``a*x_{i,j}`` has one shape for every j), its own input
``_u`` and the first states of other subsystems ``_f0, _f1, ...`` in order of first
appearance. Expressions with the same canonical form share one *program* (for an
accumulator machine, see :data:`.contract.OPCODES` and :class:`_Emitter`) and one group of
members, each
with an output index, its subsystem, the plant-state indices of the states it reads and its
places in the plant's *trig table* (an *index table*) and its numbers (a *parameter
table*). The evaluator (``plant_eval_src.py``) is plant-independent source, compiled
once with the integrators, so a new plant, a new expression shape or a changed number never
recompiles anything: the plant is data.

So the interconnection is evaluated sparsely — each psi touches only the ``x_{l,1}`` it names,
no N x N matrix exists — and a ring of 10^4 identical pendulums is one program and one table.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field

import numpy as np

from ...expr import Binary, Call, Expr, Num, Unary, Var, evaluate
from ...model.plant import Plant
from .contract import (
    META_COLUMNS,
    META_DEPTH,
    META_KIND,
    META_KIND_COS,
    META_KIND_PROGRAM,
    META_KIND_SIN,
    META_MEMBERS,
    OPCODES,
)

_STATE = re.compile(r"^x(\d+)_(\d+)$")


#: opcodes of the canonical postfix form that keys a *shape* (:func:`shape_key`): loads push
#: one value (their argument: a relative state offset, a foreign slot or a parameter slot),
#: operators pop their operands and push the result; ``sqr/cube/quart`` are ``**`` with a
#: literal exponent 2, 3, 4, ``pow`` any other.
SHAPE_OPCODES: dict[str, int] = {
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

_ARITH = ("+", "-", "*", "/")

_FUNCS = {"log": "log", "ln": "log"}


@dataclass
class ShapeGroup:
    """Members sharing one canonical expression: its program, their index and parameter tables."""

    program: tuple[int, ...]  #: flat (opcode, argument) pairs of the accumulator machine
    depth: int  #: slots the program needs per member: its stack, then its registers
    n_foreign: int
    n_params: int
    slots: tuple[str, ...] = ()  #: canonical state of each state slot (``_o1``, ``_r0``, ``_f0``)
    trig: tuple[tuple[str, str], ...] = ()  #: ``(sin|cos, state slot)`` of each trig-table read
    kind: int = 0  #: 0 a program; 1, 2: the trig table's sines, cosines (rows: place, state)
    ints: list[list[int]] = field(default_factory=list)  #: per member: out, sub, states...
    floats: list[list[float]] = field(default_factory=list)  #: per member: parameters


def shape_key(tree: Expr) -> tuple[int, ...]:
    """Canonical postfix form of a canonical tree: the key of its shape (group)."""
    code: list[int] = []

    def walk(e: Expr) -> None:
        if isinstance(e, Var):
            name = e.name
            if name in ("t", "_u", "_o1"):
                code.extend((SHAPE_OPCODES[name], 0))
            elif name.startswith("_r"):
                rel = -int(name[3:]) if name[2] == "m" else int(name[2:])
                code.extend((SHAPE_OPCODES["rel"], rel))
            elif name.startswith("_f"):
                code.extend((SHAPE_OPCODES["foreign"], int(name[2:])))
            elif name.startswith("_p"):
                code.extend((SHAPE_OPCODES["param"], int(name[2:])))
            else:
                raise ValueError(f"unexpected slot {name!r} in a canonical expression")
        elif isinstance(e, Num):
            raise ValueError("a canonical expression holds numbers only as parameters")
        elif isinstance(e, Unary):
            walk(e.operand)
            if e.op == "-":
                code.extend((SHAPE_OPCODES["neg"], 0))
        elif isinstance(e, Binary):
            if e.op == "**" and isinstance(e.right, Num):  # literal 1..4 (see _Canon)
                walk(e.left)
                if e.right.value != 1.0:
                    code.extend((SHAPE_OPCODES[_LITERAL_POWERS[e.right.value]], 0))
                return
            walk(e.left)
            walk(e.right)
            code.extend((SHAPE_OPCODES["pow" if e.op == "**" else e.op], 0))
        elif isinstance(e, Call):
            for a in e.args:
                walk(a)
            code.extend((SHAPE_OPCODES[e.func], 0))
        else:
            raise TypeError(f"unknown expression node {e!r}")

    walk(tree)
    return tuple(code)


def _strip(e: Expr) -> Expr:
    """``e`` without the no-op nodes (unary ``+``, ``** 1``): the nodes the program evaluates."""
    while True:
        if isinstance(e, Unary) and e.op != "-":
            e = e.operand
        elif isinstance(e, Binary) and e.op == "**" and isinstance(e.right, Num):
            if e.right.value != 1.0:
                return e
            e = e.left
        else:
            return e


def _children(e: Expr) -> tuple[Expr, ...]:
    if isinstance(e, Unary):
        return (_strip(e.operand),)
    if isinstance(e, Binary):
        if e.op == "**" and isinstance(e.right, Num):
            return (_strip(e.left),)
        return (_strip(e.left), _strip(e.right))
    if isinstance(e, Call):
        return tuple(_strip(a) for a in e.args)
    return ()


class _Emitter:
    """One canonical tree as a program of the accumulator machine (:data:`OPCODES`).

    Every operation of the tree is performed once, with the same operands in the same order,
    so the value is bit-identical to a plain postfix evaluation: a repeated sub-expression
    (same canonical form, such as ``sin(x_{i,1})`` in Example 2) is computed once and read
    back from a register (the same IEEE operations give the same double), and an operator
    whose operand is a leaf reads it directly instead of from the stack.
    """

    def __init__(self, tree: Expr, fuse: bool = True):
        self.fuse = fuse  # False: a plain postfix program (no registers, no fused operands)
        self.ids: dict[tuple, int] = {}  # hash-consing: node key -> id
        self.uses: dict[int, int] = {}  # uses of each node id when a repeat is not re-entered
        self.node_id: dict[int, int] = {}  # id(node) -> node id
        self.code: list[int] = []
        self.slots: list[str] = []
        self.reg: dict[int, int] = {}  # node id -> register, once computed
        self.n_regs = 0
        self.reg_ops: list[int] = []  # positions of the operators that name a register
        self.trig: list[tuple[str, str]] = []  # (sin|cos, state slot) read from the trig table
        self.trig_ops: list[int] = []  # positions of the push_T operators
        self.sp = self.depth = 0
        root = _strip(tree)
        self._count(root)
        self._emit(root)

    def _key(self, e: Expr) -> int:
        nid = self.node_id.get(id(e))
        if nid is None:
            if isinstance(e, Var):
                key: tuple = ("v", e.name)
            elif isinstance(e, Unary):
                key = ("neg", self._key(_children(e)[0]))
            elif isinstance(e, Binary):
                op = e.op if not isinstance(e.right, Num) else f"**{e.right.value}"
                key = (op, *(self._key(c) for c in _children(e)))
            elif isinstance(e, Call):
                key = (_FUNCS.get(e.func, e.func), *(self._key(c) for c in _children(e)))
            else:
                raise TypeError(f"unknown expression node {e!r}")
            nid = self.ids.setdefault(key, len(self.ids))
            self.node_id[id(e)] = nid
        return nid

    def _count(self, root: Expr) -> None:
        """Uses of every sub-expression, a repeat not entered (its inside is computed once)."""
        seen: set[int] = set()
        todo = [root]
        while todo:
            node = todo.pop()
            nid = self._key(node)
            self.uses[nid] = self.uses.get(nid, 0) + 1
            if nid not in seen:
                seen.add(nid)
                todo.extend(_children(node))

    def _op(self, name: str, arg: int = 0, push: int = 0) -> None:
        if name.endswith("R") or name.startswith("R") or name == "store":
            self.reg_ops.append(len(self.code))  # its register: placed above the stack
        elif name == "push_T":
            self.trig_ops.append(len(self.code))  # its row entry: after the state slots
        self.code.extend((OPCODES[name], arg))
        self.sp += push
        self.depth = max(self.depth, self.sp)

    def _leaf(self, e: Expr) -> tuple[str, int] | None:
        """``(kind, argument)`` if ``e`` is read directly: a parameter, a state, a register."""
        if isinstance(e, Var):
            if e.name.startswith("_p"):
                return "P", int(e.name[2:])
            if e.name.startswith(("_o", "_r", "_f")):
                if e.name not in self.slots:
                    self.slots.append(e.name)
                return "X", self.slots.index(e.name)
            return None
        r = self.reg.get(self._key(e))
        return None if r is None else ("R", r)

    def _operand(self, e: Expr) -> tuple[str, int] | None:
        """The leaf an operator reads directly (none in a plain postfix program)."""
        return self._leaf(e) if self.fuse else None

    def _emit(self, e: Expr) -> None:
        """Code that pushes ``acc`` and leaves the value of ``e`` in ``acc`` (net: one push)."""
        leaf = self._leaf(e)
        if leaf is not None:
            self._op(f"push_{leaf[0]}", leaf[1], 1)
            return
        if isinstance(e, Var):  # t or the own input
            self._op("push_t" if e.name == "t" else "push_u", 0, 1)
            return
        kids = _children(e)
        if isinstance(e, Binary) and e.op in _ARITH:
            left, right = kids
            ll = self._operand(left)
            if ll is not None and self._operand(right) is None:
                self._emit(right)  # reading the leaf after it changes nothing (no effects)
                self._op(f"{ll[0]}{e.op}acc", ll[1])
            else:
                self._emit(left)
                rl = self._operand(right)  # a register may hold it now (computed in ``left``)
                if rl is not None:
                    self._op(f"acc{e.op}{rl[0]}", rl[1])
                else:
                    self._emit(right)
                    self._op(f"stk{e.op}acc", 0, -1)
        elif isinstance(e, Binary) and isinstance(e.right, Num):  # a literal power 2..4
            self._emit(kids[0])
            self._op(_LITERAL_POWERS[e.right.value])
        elif isinstance(e, Binary | Call) and len(kids) == 2:  # pow, atan2, min, max
            self._emit(kids[0])
            self._emit(kids[1])
            self._op("stkpowacc" if isinstance(e, Binary) else f"stk{e.func}acc", 0, -1)
        elif isinstance(e, Unary):
            self._emit(kids[0])
            self._op("neg")
        elif isinstance(e, Call):
            arg = self._operand(kids[0])
            if e.func in ("sin", "cos") and arg is not None and arg[0] == "X":
                key = (e.func, self.slots[arg[1]])
                if key not in self.trig:
                    self.trig.append(key)
                self._op("push_T", self.trig.index(key), 1)
            else:
                self._emit(kids[0])
                self._op(_FUNCS.get(e.func, e.func))
        else:
            raise TypeError(f"unknown expression node {e!r}")
        nid = self._key(e)
        if self.fuse and self.uses[nid] > 1:  # needed again: keep it in a register
            self.reg[nid] = self.n_regs
            self._op("store", self.n_regs)
            self.n_regs += 1

    def program(self) -> tuple[tuple[int, ...], int, tuple[str, ...], tuple[tuple[str, str], ...]]:
        """``(code, slots per member, state slots, trig reads)``: see :func:`program`."""
        code = list(self.code)
        for c in self.reg_ops:  # a member's slice: its stack, then its registers
            code[c + 1] += self.depth
        for c in self.trig_ops:  # a member's row: its states, then its trig-table places
            code[c + 1] += len(self.slots)
        return tuple(code), self.n_regs + self.depth, tuple(self.slots), tuple(self.trig)


def program(tree: Expr, fuse: bool = True) -> tuple:
    """Program of a canonical tree for the accumulator machine: ``(code, depth, state slots,
    trig reads)`` (``depth``: stack plus register slots per member; slot names in order of
    first use; trig reads ``(sin|cos, slot)``, each a place in the member's row)).
    ``fuse=False`` gives the plain postfix program of the same tree (loads, then operators on
    the stack: the reference the tests hold the fused programs to, bit for bit)."""
    return _Emitter(tree, fuse).program()


def _fold(e: Expr) -> Num | None:
    """The constant subtree ``e`` as one number, or None where Python's ``math`` raises
    (``log(-1.3)``, an overflowing ``exp``): that subtree is left to the evaluator, whose
    IEEE arithmetic gives the NaN or inf the run then reports as a non-finite value."""
    try:
        return Num(evaluate(e, {}))
    except (ValueError, OverflowError):
        return None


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
            folded = _fold(e)
            if folded is not None:
                e = folded
        if isinstance(e, Num):
            self.params.append(e.value)
            return Var(f"_p{len(self.params) - 1}")
        if isinstance(e, Var):
            return Var(self._var(e.name))
        if isinstance(e, Unary):
            return Unary(e.op, self(e.operand))
        if isinstance(e, Binary):
            if e.op == "**" and self._constant(e.right):
                k = _fold(e.right)
                if k is not None and (k.value == 1.0 or k.value in _LITERAL_POWERS):
                    k = k.value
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


def _state_index(slot: str, c: _Canon, out: int, base: int) -> int:
    """Plant-state index of a canonical state slot of a member with output ``out``."""
    if slot == "_o1":
        return base
    if slot.startswith("_f"):
        return c.foreign[int(slot[2:])]
    return out + (-int(slot[3:]) if slot[2] == "m" else int(slot[2:]))


def _group(groups: dict, tree: Expr, c: _Canon, out: int, sub: int, base: int, fuse: bool):
    """Add one member (canonical ``tree``, its ``_Canon``) to the group of its shape; its row
    names the trig-table entries it reads (``groups[None]``: (sin|cos, state) -> place)."""
    key = shape_key(tree)
    g = groups.get(key)
    if g is None:
        code, depth, slots, trig = program(tree, fuse)
        g = groups[key] = ShapeGroup(code, depth, len(c.foreign), len(c.params), slots, trig)
    states = [_state_index(s, c, out, base) for s in g.slots]
    table = groups.setdefault(None, {})
    places = [table.setdefault((f, states[g.slots.index(s)]), len(table)) for f, s in g.trig]
    g.ints.append([out, sub, *states, *places])
    g.floats.append(c.params)


def _with_trig_table(groups: dict) -> list[ShapeGroup]:
    """The trig table (its sines, then its cosines: rows ``place, state``), then the groups."""
    table = groups.pop(None, {})
    head = []
    for kind, func in ((META_KIND_SIN, "sin"), (META_KIND_COS, "cos")):
        rows = [[place, k] for (f, k), place in table.items() if f == func]
        if rows:
            head.append(ShapeGroup((), 0, 0, 0, kind=kind, ints=rows, floats=[[]] * len(rows)))
    return head + list(groups.values())


def psi_groups(plant: Plant, fuse: bool = True) -> list[ShapeGroup]:
    """Group every psi_{i,j} of ``plant`` by canonical shape (order of first appearance);
    ``fuse=False``: plain postfix programs (see :func:`program`)."""
    off = plant.offsets
    groups: dict[tuple[int, ...], ShapeGroup] = {}
    for i, s in enumerate(plant.subsystems, 1):
        for j, e in enumerate(s.psi):
            c = _Canon(i, off, j + 1)
            _group(groups, c(e), c, off[i - 1] + j, i - 1, off[i - 1], fuse)
    return _with_trig_table(groups)


def phi_groups(plant: Plant, fuse: bool = True) -> list[ShapeGroup]:
    """Group every phi_i(t) of ``plant`` by canonical shape (``fuse``: see :func:`program`)."""
    groups: dict[tuple[int, ...], ShapeGroup] = {}
    off = plant.offsets  # a property computing a cumsum: once, not per subsystem
    for i, s in enumerate(plant.subsystems, 1):
        c = _Canon(i, off)
        _group(groups, c(s.sensitivity), c, i - 1, i - 1, off[i - 1], fuse)
    return _with_trig_table(groups)


@dataclass(frozen=True)
class PlantTables:
    """Flat tables the evaluator reads: ``it`` ints (programs, then member tables), ``ft``
    floats (parameters), ``meta`` (groups, 10): see :data:`.contract.META_COLUMNS`."""

    it: np.ndarray
    ft: np.ndarray
    meta: np.ndarray
    #: what is derived from the tables once (the stack size, the Jacobian's colouring per
    #: layout): a plant's tables are built once per process (``compile_plant``) and read
    #: by every run
    memo: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def stack_size(self) -> int:
        """Scratch of the evaluator, ``System.stack`` (computed once: :meth:`_stack_size`)."""
        size = self.memo.get("stack_size")
        if size is None:
            size = self.memo["stack_size"] = self._stack_size()
        return size

    def _stack_size(self) -> int:
        """Scratch of the evaluator (``System.stack``): the trig table, then a slice for
        every member of the largest group at once; and a tail of ``members + 2`` slots the
        evaluator never touches, the driver's cache of phi_i(t) (``_phi``: t, the tag of the
        phi tables, N values; N <= the members of either table)."""
        m = self.meta
        if not m.shape[0]:
            return 3
        members = m[:, META_MEMBERS]
        program = m[:, META_KIND] == META_KIND_PROGRAM
        table = int(members[~program].sum())
        return (
            table
            + max(1, int((members * m[:, META_DEPTH]).max()))
            + int(members[program].sum())
            + 2
        )


def tables(groups: list[ShapeGroup]) -> PlantTables:
    ints: list[int] = []
    prog_at = []
    for g in groups:
        prog_at.append(len(ints))
        ints.extend(g.program)
    floats, meta = [], []
    for g, po in zip(groups, prog_at, strict=True):
        stride = len(g.ints[0])
        program = g.kind == META_KIND_PROGRAM
        row = {
            "members": len(g.ints),
            "io": len(ints),
            "stride": stride,
            "fo": len(floats),
            "n_params": g.n_params,
            "po": po,
            "n_ops": len(g.program) // 2,
            "depth": max(g.depth, 1) if program else 0,
            "kind": g.kind,
            "n_states": len(g.slots) if program else 0,
        }
        meta.append(tuple(row[c] for c in META_COLUMNS))
        for row in g.ints:
            ints.extend(row)
        for row in g.floats:
            floats.extend(row)
    it = np.asarray(ints if ints else [0], dtype=np.int64)
    meta = np.asarray(meta, dtype=np.int64).reshape(-1, len(META_COLUMNS))
    return PlantTables(it, np.asarray([*floats, _tag(it, floats, meta)]), meta)


def _tag(it: np.ndarray, floats: list[float], meta: np.ndarray) -> float:
    """A number in [2, 3) that names the tables' content (the last entry of ``ft``, read by
    no program): a cached phi_i(t) is valid only under the tag of the tables that made it."""
    h = hashlib.sha256(it.tobytes() + np.asarray(floats, float).tobytes() + meta.tobytes())
    return 2.0 + (int.from_bytes(h.digest()[:8], "little") >> 12) / 2.0**52
