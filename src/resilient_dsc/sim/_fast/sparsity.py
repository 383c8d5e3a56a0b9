"""Structural pattern of the closed-loop Jacobian and a column colouring (coloured FD).

The compiled stiff methods (LSODA in ``multistep_src.py``, ROS34PW2 in ``rosenbrock_src.py``)
build ``J = df/dX`` by forward differences. Perturbing one column per right-hand-side call
costs ``n`` calls per Jacobian; perturbing every column of one *colour* at once costs one
call per colour, if no two columns of a colour reach a common row.

The pattern is read off the structure of (1) and the decentralised controllers (docs/method.md
§2-§3). With the layout of :mod:`.system` (plant states of every subsystem first, then the
controller states), the rows of subsystem ``i`` (its plant states x_{i,1..n_i} and its
controller states) read only

* subsystem ``i``'s own plant and controller states: psi_{i,j} may read any x_{i,m} and its
  own input ``u_i``; the chain x_{i,j}' = x_{i,j+1} + ... and x_{i,n_i}' = u_i + ...; the
  controller of ``i`` reads y_i = phi_i(t) x_{i,1} and its own state (phi_i depends on t only);
* the first states x_{l,1} of the other subsystems its psi_{i,j} name (the state slots of
  the member index rows of :class:`.codegen.PlantTables`: ``out, subsystem, states...,
  trig places...``, the number of state slots in the ``n_states`` column of ``meta``).

So the pattern of a row block is the block's own columns plus its named foreign first
states: a superset of the true dependence (in sampled-data hold mode the controller rows are
zero, a subset again). Every row of a coloured call then sees exactly the inputs of the
one-column call of its column, so the coloured Jacobian is bit-identical to the column-by-
column one (docs/multistep.md).

Arrays (all ``int64``), CSC-like:

* ``col_ptr`` (n + 1), ``col_rows``: the rows of column ``j`` are
  ``col_rows[col_ptr[j]:col_ptr[j + 1]]``, ascending;
* ``colour_ptr`` (colours + 1), ``colour_cols`` (n): the columns of colour ``c`` are
  ``colour_cols[colour_ptr[c]:colour_ptr[c + 1]]``, ascending.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .codegen import PlantTables
from .contract import (
    LY_CEND,
    LY_CSTART,
    LY_N,
    META_IO,
    META_KIND,
    META_KIND_PROGRAM,
    META_MEMBERS,
    META_NSTATES,
    META_STRIDE,
    ROW_STATES,
    ROW_SUB,
)


@dataclass(frozen=True)
class Colouring:
    """A Jacobian pattern (CSC) and a colouring of its columns (module docstring)."""

    col_ptr: np.ndarray
    col_rows: np.ndarray
    colour_ptr: np.ndarray
    colour_cols: np.ndarray

    @property
    def n_colours(self) -> int:
        return int(self.colour_ptr.size - 1)


def _owners(sysint: np.ndarray) -> np.ndarray:
    """The row block (subsystem) of every state: plant states first, then controllers."""
    ids = np.arange(sysint.shape[0], dtype=np.int64)
    return np.concatenate(
        [
            np.repeat(ids, sysint[:, LY_N]),
            np.repeat(ids, sysint[:, LY_CEND] - sysint[:, LY_CSTART]),
        ]
    )


def _foreign_pairs(psi: PlantTables) -> tuple[np.ndarray, np.ndarray]:
    """``(subsystems, plant states)`` read by the psi members (one entry a state slot of a
    member row ``out, sub, states..., trig places...``; the trig table's own rows read only
    states that a member names too): own states and the foreign first states."""
    subs, cols = [np.empty(0, dtype=np.int64)], [np.empty(0, dtype=np.int64)]
    for row in psi.meta.tolist():
        M, io, stride = row[META_MEMBERS], row[META_IO], row[META_STRIDE]
        k = row[META_NSTATES]
        if row[META_KIND] == META_KIND_PROGRAM and k > 0 and M > 0:
            tab = psi.it[io : io + M * stride].reshape(M, stride)
            subs.append(np.repeat(tab[:, ROW_SUB], k))
            cols.append(tab[:, ROW_STATES : ROW_STATES + k].ravel())
    return np.concatenate(subs).astype(np.int64), np.concatenate(cols).astype(np.int64)


def _csc(major: np.ndarray, minor: np.ndarray, n_major: int, n_minor: int):
    """``(ptr, minors)`` of the unique pairs, sorted by major then minor."""
    key = np.sort(major * n_minor + minor)
    key = key[np.concatenate(([True], key[1:] != key[:-1]))]
    ptr = np.zeros(n_major + 1, dtype=np.int64)
    np.cumsum(np.bincount(key // n_minor, minlength=n_major), out=ptr[1:])
    return ptr, (key % n_minor).astype(np.int64)


def block_incidence(psi: PlantTables, sysint: np.ndarray, n_states: int):
    """``(ptr, blocks, owner)``: per column the row blocks it reaches (its own and those whose
    psi name it), CSC-like, and the block of every row."""
    owner = _owners(sysint)
    if owner.size != n_states:
        raise ValueError(f"layout covers {owner.size} states, the loop has {n_states}")
    fsub, fcol = _foreign_pairs(psi)
    cols = np.concatenate([np.arange(n_states, dtype=np.int64), fcol])
    ptr, blocks = _csc(cols, np.concatenate([owner, fsub]), n_states, sysint.shape[0])
    return ptr, blocks, owner


def jacobian_pattern(
    psi: PlantTables, sysint: np.ndarray, n_states: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(col_ptr, col_rows)``: the structural pattern of the closed-loop Jacobian."""
    return _rows_of_blocks(*block_incidence(psi, sysint, n_states), sysint.shape[0])


def _rows_of_blocks(ptr, blocks, owner, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The pattern (CSC) of the column -> block incidence ``(ptr, blocks)``."""
    n_states = owner.size
    brows = np.argsort(owner, kind="stable")  # rows of each block, ascending
    bptr = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=N), out=bptr[1:])
    count = bptr[blocks + 1] - bptr[blocks]  # rows of each (column, block) pair
    col_of = np.repeat(np.repeat(np.arange(n_states, dtype=np.int64), np.diff(ptr)), count)
    start = np.repeat(bptr[blocks] - np.cumsum(count) + count, count)
    rows = brows[start + np.arange(int(count.sum()))]
    return _csc(col_of, rows, n_states, n_states)


def colour_columns(
    ptr: np.ndarray, members: np.ndarray, size: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy colouring: column ``j`` reaches ``members[ptr[j]:ptr[j + 1]]`` (rows, or row
    blocks); in order of decreasing ``size`` (default: members) each column takes the lowest
    colour no column reaching one of its members has (a bit mask of colours per member)."""
    n = ptr.size - 1
    size = np.diff(ptr) if size is None else size
    p, m = ptr.tolist(), members.tolist()
    used = [0] * (max(m) + 1 if m else 1)
    colour = [0] * n
    for j in np.argsort(-size, kind="stable").tolist():
        mine = m[p[j] : p[j + 1]]
        taken = 0
        for r in mine:
            taken |= used[r]
        c = (~taken & (taken + 1)).bit_length() - 1  # lowest free colour
        colour[j] = c
        for r in mine:
            used[r] |= 1 << c
    col = np.asarray(colour, dtype=np.int64)
    colour_ptr = np.zeros(int(col.max(initial=-1)) + 2, dtype=np.int64)
    np.cumsum(np.bincount(col, minlength=colour_ptr.size - 1), out=colour_ptr[1:])
    return colour_ptr, np.argsort(col, kind="stable").astype(np.int64)  # ascending per colour


def jacobian_colouring(psi: PlantTables, sysint: np.ndarray, n_states: int) -> Colouring:
    """The pattern of :func:`jacobian_pattern` and its colouring by :func:`colour_columns`."""
    ptr, blocks, owner = block_incidence(psi, sysint, n_states)
    col_ptr, col_rows = _rows_of_blocks(ptr, blocks, owner, sysint.shape[0])
    # the rows of a column are whole row blocks: colouring the blocks colours the rows
    return Colouring(col_ptr, col_rows, *colour_columns(ptr, blocks, np.diff(col_ptr)))


def column_by_column(n_states: int) -> Colouring:
    """One column per colour and every row in every column's pattern: the plain forward
    difference (the coloured code then does exactly what the column-by-column one did)."""
    n = n_states
    col_ptr = np.arange(0, n * n + 1, n, dtype=np.int64)
    col_rows = np.tile(np.arange(n, dtype=np.int64), n)
    return Colouring(
        col_ptr, col_rows, np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int64)
    )
