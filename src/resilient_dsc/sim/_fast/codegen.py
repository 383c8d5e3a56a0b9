"""Plant psi_{i,j} and phi_i(t) as compiled loops, one per distinct expression *shape*.

Every expression tree of the scenario (from :mod:`resilient_dsc.scenarios.expr`, never user
text) is *canonicalised*: its numbers become parameter slots ``_p0, _p1, ...`` (exponents of
``**`` stay literal, so ``emit`` keeps writing ``x*x`` for ``x**2``), its own first state
becomes ``_o1``, its other own states ``x_{i,m}`` are addressed *relative to the output*
``x_{i,j}`` (slot ``_r{m-j}``, so ``a*x_{i,j}`` has one shape for every j), its own input
``_u`` and the first states of other subsystems ``_f0, _f1, ...`` in order of first
appearance. Expressions with the same canonical source share one generated
loop that reads, per member, an output index, its subsystem, its state offset, the indices of
its foreign first states (an *index table*) and its numbers (a *parameter table*).

So the interconnection is evaluated sparsely — each psi touches only the ``x_{l,1}`` it names,
no N x N matrix exists — and a ring of 10^4 identical pendulums compiles as one short loop
whatever N is (the compiled code is even shared between ring sizes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ...model.plant import Plant
from ...scenarios.expr import Binary, Call, Expr, Num, Unary, Var, emit, evaluate

_STATE = re.compile(r"^x(\d+)_(\d+)$")


@dataclass
class ShapeGroup:
    """Members sharing one canonical expression: their index and parameter tables."""

    source: str  #: canonical expression source (slots written as table reads)
    n_foreign: int
    n_params: int
    ints: list[list[int]] = field(default_factory=list)  #: per member: out, sub, base, f...
    floats: list[list[float]] = field(default_factory=list)  #: per member: parameters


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
                # literal exponent, so emit keeps writing x*x for x**2
                return Binary(e.op, self(e.left), Num(evaluate(e.right, {})))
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


def _slots(n_foreign: int, n_params: int, orders_max: int) -> dict[str, str]:
    slots = {"t": "t", "_u": "u[it[k + 1]]", "_o1": "x[b]"}
    for d in range(-orders_max, orders_max + 1):
        name = f"_r{d}".replace("-", "m")
        slots[name] = "x[it[k]]" if d == 0 else f"x[it[k] + {d}]" if d > 0 else f"x[it[k] - {-d}]"
    slots.update({f"_f{m}": f"x[it[k + {3 + m}]]" for m in range(n_foreign)})
    slots.update({f"_p{m}": f"ft[q + {m}]" for m in range(n_params)})
    return slots


def psi_groups(plant: Plant) -> list[ShapeGroup]:
    """Group every psi_{i,j} of ``plant`` by canonical shape (order of first appearance)."""
    off = plant.offsets
    nmax = max(plant.orders)
    groups: dict[str, ShapeGroup] = {}
    for i, s in enumerate(plant.subsystems, 1):
        for j, e in enumerate(s.psi):
            c = _Canon(i, off, j + 1)
            tree = c(e)
            nf, npar = len(c.foreign), len(c.params)
            src = emit(tree, _slots(nf, npar, nmax))
            g = groups.get(src)
            if g is None:
                g = groups[src] = ShapeGroup(src, nf, npar)
            g.ints.append([off[i - 1] + j, i - 1, off[i - 1], *c.foreign])
            g.floats.append(c.params)
    return list(groups.values())


def phi_groups(plant: Plant) -> list[ShapeGroup]:
    """Group every phi_i(t) of ``plant`` by canonical shape."""
    groups: dict[str, ShapeGroup] = {}
    off = plant.offsets  # a property computing a cumsum: once, not per subsystem
    for i, s in enumerate(plant.subsystems, 1):
        c = _Canon(i, off)
        tree = c(s.sensitivity)
        npar = len(c.params)
        src = emit(tree, {"t": "t", **{f"_p{m}": f"ft[q + {m}]" for m in range(npar)}})
        g = groups.get(src)
        if g is None:
            g = groups[src] = ShapeGroup(src, 0, npar)
        g.ints.append([i - 1])
        g.floats.append(c.params)
    return list(groups.values())


@dataclass(frozen=True)
class PlantTables:
    """Flat tables the generated loops read: ``it`` ints, ``ft`` floats, ``meta`` (S, 3)."""

    it: np.ndarray
    ft: np.ndarray
    meta: np.ndarray  #: per shape: members M, int offset, float offset


def tables(groups: list[ShapeGroup]) -> PlantTables:
    ints, floats, meta = [], [], []
    io = fo = 0
    for g in groups:
        meta.append((len(g.ints), io, fo))
        for row in g.ints:
            ints.extend(row)
        for row in g.floats:
            floats.extend(row)
        io = len(ints)
        fo = len(floats)
    return PlantTables(
        np.asarray(ints, dtype=np.int64),
        np.asarray(floats if floats else [0.0], dtype=np.float64),
        np.asarray(meta, dtype=np.int64).reshape(-1, 3),
    )


def plant_source(psi: list[ShapeGroup], phi: list[ShapeGroup]) -> str:
    """Source of ``psi_all(t, x, u, out, it, ft, meta)`` and ``phi_all(t, phi, it, ft, meta)``.

    Only canonical sources built by :func:`~resilient_dsc.scenarios.expr.emit` from the safe
    tree, integer literals and fixed table reads appear in it.
    """
    lines: list[str] = []
    for s, g in enumerate(psi):
        stride = 3 + g.n_foreign
        lines += [
            "@_inline",
            f"def _psi_{s}(t, x, u, out, it, ft, M, io, fo):",
            "    for r in prange(M):",
            f"        k = io + r * {stride}",
            f"        q = fo + r * {g.n_params}",
            "        b = it[k + 2]",
            f"        out[it[k]] = {g.source}",
            "",
        ]
    for s, g in enumerate(phi):
        lines += [
            "@_inline",
            f"def _phi_{s}(t, phi, it, ft, M, io, fo):",
            "    for r in prange(M):",
            f"        q = fo + r * {g.n_params}",
            f"        phi[it[io + r]] = {g.source}",
            "",
        ]
    lines += ["@_inline", "def psi_all(t, x, u, out, it, ft, meta):"]
    lines += [
        f"    _psi_{s}(t, x, u, out, it, ft, meta[{s}, 0], meta[{s}, 1], meta[{s}, 2])"
        for s in range(len(psi))
    ]
    lines += ["", "", "@_inline", "def phi_all(t, phi, it, ft, meta):"]
    lines += [
        f"    _phi_{s}(t, phi, it, ft, meta[{s}, 0], meta[{s}, 1], meta[{s}, 2])"
        for s in range(len(phi))
    ]
    return "\n".join(lines) + "\n"
