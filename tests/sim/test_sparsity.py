"""The Jacobian pattern and its column colouring (sim/_fast/sparsity.py), against the
reference right-hand side ``ClosedLoop.rhs``: pure Python, no compiled engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from resilient_dsc.control import make_controller
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.sim._fast.codegen import psi_groups, tables
from resilient_dsc.sim._fast.sparsity import (
    colour_columns,
    column_by_column,
    jacobian_colouring,
)
from resilient_dsc.sim._fast.system import layout
from resilient_dsc.sim.closed_loop import ClosedLoop
from resilient_dsc.sim.simulate import resolve_gains

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = [
    "example1",
    "example2",
    str(ROOT / "examples" / "three_chains.toml"),
    str(ROOT / "benchmarks" / "data" / "user3x3.toml"),
    str(ROOT / "tests" / "data" / "diverging.toml"),  # domination controllers
]


def loop_and_colouring(name: str):
    sc = load_scenario(name)
    gains = resolve_gains(sc, None)
    lay = layout(sc.plant, gains)
    jac = jacobian_colouring(tables(psi_groups(sc.plant)), lay.sysint, lay.n_states)
    return ClosedLoop(sc.plant, [make_controller(g) for g in gains]), jac


def pattern_matrix(jac) -> np.ndarray:
    n = jac.col_ptr.size - 1
    M = np.zeros((n, n), dtype=bool)
    for j in range(n):
        M[jac.col_rows[jac.col_ptr[j] : jac.col_ptr[j + 1]], j] = True
    return M


@pytest.mark.parametrize("name", SCENARIOS)
def test_pattern_holds_every_numerical_dependence(name):
    """Every column of the reference RHS perturbed (large and small increments, random
    states and times): no changed row falls outside the column's pattern."""
    loop, jac = loop_and_colouring(name)
    n = loop.n_states
    M = pattern_matrix(jac)
    rng = np.random.default_rng(1)
    seen = np.zeros((n, n), dtype=bool)
    for _ in range(3):
        t = float(rng.uniform(0.0, 10.0))
        X = rng.normal(0.0, 1.0, n)
        f0 = loop.rhs(t, X)
        for j in range(n):
            for dx in (1e-6, 0.3):
                Xp = X.copy()
                Xp[j] += dx
                changed = loop.rhs(t, Xp) != f0
                assert not (changed & ~M[:, j]).any(), (j, np.flatnonzero(changed & ~M[:, j]))
                seen[:, j] |= changed
    assert seen.any(axis=0).all()  # every column reaches some row: the check has teeth


@pytest.mark.parametrize("name", SCENARIOS)
def test_colouring_is_valid(name):
    """Every column has exactly one colour and the columns of a colour share no row."""
    _, jac = loop_and_colouring(name)
    n = jac.col_ptr.size - 1
    assert sorted(jac.colour_cols.tolist()) == list(range(n))
    M = pattern_matrix(jac)
    for c in range(jac.n_colours):
        cols = jac.colour_cols[jac.colour_ptr[c] : jac.colour_ptr[c + 1]]
        assert cols.size > 0 and np.all(np.diff(cols) > 0)  # ascending, non-empty
        assert M[:, cols].sum(axis=1).max() <= 1
    for a in (jac.col_ptr, jac.col_rows, jac.colour_ptr, jac.colour_cols):
        assert a.dtype == np.int64


def test_colours_of_the_examples():
    """Example 2: subsystem 3's block (6 columns) and the first states x_{1,1}, x_{2,1} that
    reach every block form a clique of 8 columns: 8 colours is the optimum."""
    counts = {name: loop_and_colouring(name)[1].n_colours for name in SCENARIOS[:4]}
    assert list(counts.values()) == [10, 8, 11, 11]


def test_ring_colours_do_not_grow_with_the_ring():
    """A ring of identical pendulums: the same few colours for any length."""
    c = [loop_and_colouring(f"ring:{N}")[1] for N in (10, 200)]
    assert c[0].n_colours == c[1].n_colours <= 8
    assert c[1].col_ptr.size - 1 == 200 * 6


def test_greedy_colouring_of_small_patterns():
    diag = colour_columns(np.arange(5, dtype=np.int64), np.arange(4, dtype=np.int64))
    assert diag[0].tolist() == [0, 4] and diag[1].tolist() == [0, 1, 2, 3]
    dense = column_by_column(3)
    ptr, cols = colour_columns(dense.col_ptr, dense.col_rows)
    assert ptr.tolist() == [0, 1, 2, 3] and sorted(cols.tolist()) == [0, 1, 2]
    # a path 0-1-2 (columns j, j+1 share row j): two colours, the ends together
    ptr, cols = colour_columns(np.array([0, 1, 3, 4]), np.array([0, 0, 1, 1]))
    assert ptr.tolist() == [0, 1, 3] and cols.tolist() == [1, 0, 2]
