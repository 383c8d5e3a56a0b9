"""The coloured finite-difference Jacobian of the compiled LSODA and ROS34PW2.

The oracle is the same engine fed :func:`~resilient_dsc.sim._fast.sparsity.column_by_column`
(one column per colour, every row in every pattern): exactly the one-call-per-column
difference the engine ran before the colouring. The coloured matrices must equal it bit for
bit, so whole runs take the same steps and give the same signals, with ``n - colours``
fewer calls per Jacobian.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from resilient_dsc import simulate, simulate_batch
from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.sim import compiled
from resilient_dsc.sim._fast.modules import engine_module
from resilient_dsc.sim._fast.sparsity import column_by_column
from resilient_dsc.sim.simulate import resolve_gains

TOL = {"backend": "compiled", "rtol": 1e-6, "atol": 1e-9}


def per_column(S):
    """``S`` with the column-by-column difference in place of the colouring."""
    d = column_by_column(S.layout[-1, 3])
    return S._replace(
        jac_col_ptr=d.col_ptr,
        jac_col_rows=d.col_rows,
        jac_colour_ptr=d.colour_ptr,
        jac_colour_cols=d.colour_cols,
    )


@pytest.fixture
def uncoloured(monkeypatch):
    """Every compiled run of the test prepared with :func:`per_column`."""
    prepare = compiled.prepare

    def dense(*args, **kw):
        p = prepare(*args, **kw)
        return compiled.Prepared(p.plant, p.layout, per_column(p.S), p.x0)

    monkeypatch.setattr(compiled, "prepare", dense)


def n_colours(S) -> int:
    return S.jac_colour_ptr.size - 1


def nan_scenario():
    """psi_{1,2} = sqrt(-x_{1,2}) + sqrt(-x_{2,1}): at a zero state a column perturbation of
    x_{1,2} or x_{2,1} makes the derivative NaN (x_{2,1} is a foreign state: another colour)."""
    sub = {"sensitivity": "1", "controller": {"type": "domination", "L": 3.0}}
    return scenario_from_dict(
        {
            "name": "nan-columns",
            "horizon": 1.0,
            "output_step": 0.1,
            "subsystems": [
                {**sub, "x0": [0.5, 0.0], "psi": ["0", "sqrt(-x1_2) + sqrt(-x2_1)"]},
                {**sub, "x0": [0.1, 0.0], "psi": ["0", "0.1*x1_1 + x2_2"]},
            ],
        }
    )


def prepared(sc):
    return compiled.prepare(sc.plant, resolve_gains(sc, None))


def lsoda_jacobian(mod, S, y, t=0.3, h=0.01):
    """``(P, calls, singular, bad, C)`` of ``_ms_prja`` at ``y`` (``savf = f(t, y)``)."""
    n = y.size
    C = np.zeros(mod.LSODA_CARRY_SIZE)
    C[mod.L_TN], C[mod.L_H], C[mod.L_EL0] = t, h, 1.0
    N = S.layout.shape[0]
    u, phi = np.zeros(N), np.zeros(N)
    savf = np.empty(n)
    mod._rhs_call(t, y, savf, S, u, phi)
    P = np.full((n, n), 7.0)  # every entry must be written
    piv = np.zeros(n, dtype=np.int64)
    bad = np.full(3, -1.0)
    ewt = 1.0 / (1e-6 * np.abs(y) + 1e-9)
    yy = y.copy()
    calls, singular = mod._ms_prja(
        C, yy, np.empty(n), ewt, np.empty(n), savf, P, piv, S, u, phi, bad
    )
    assert np.array_equal(yy, y)  # the perturbed entries are restored
    return P, calls, singular, bad, C


def ros_jacobian(mod, S, y, t=0.3):
    n = y.size
    N = S.layout.shape[0]
    u, phi = np.zeros(N), np.zeros(N)
    f0 = np.empty(n)
    mod._rhs_call(t, y, f0, S, u, phi)
    W, ft = np.full((n, n), 7.0), np.empty(n)
    calls = mod._fd_jacobian(t, y, f0, S, u, phi, W, ft, np.empty(n), np.empty(n), 1e-6, 1e-9)
    return W, ft, calls


@pytest.mark.parametrize("name", ["example2", "example1"])
def test_matrices_equal_the_column_by_column_ones_bit_for_bit(name):
    mod = engine_module()
    prep = prepared(load_scenario(name))
    S, D = prep.S, per_column(prep.S)
    n = prep.layout.n_states
    rng = np.random.default_rng(3)
    for _ in range(3):
        y = rng.normal(0.0, 1.0, n)
        P, calls, _, bad, C = lsoda_jacobian(mod, S, y)
        P1, calls1, _, bad1, C1 = lsoda_jacobian(mod, D, y)
        assert P.tobytes() == P1.tobytes()  # LU factors included (signed zeros too)
        assert C.tobytes() == C1.tobytes()  # the norm, the Jacobian count
        assert (calls, calls1) == (n_colours(S), n)
        assert bad[0] == bad1[0] == -1
        W, ft, calls = ros_jacobian(mod, S, y)
        W1, ft1, calls1 = ros_jacobian(mod, D, y)
        assert W.tobytes() == W1.tobytes() and ft.tobytes() == ft1.tobytes()
        assert (calls, calls1) == (n_colours(S) + 1, n + 1)
        assert np.count_nonzero(W) > n  # not trivially zero


@pytest.mark.parametrize("x12, x21", [(0.0, 0.0), (0.0, -1.0), (-1.0, 0.0)])
def test_nonfinite_column_reports_what_the_column_by_column_difference_did(x12, x21):
    """LSODA: the first non-finite row of the lowest non-finite column, even when a higher
    one shares an earlier colour; ROS34PW2: non-finite entries are 0."""
    mod = engine_module()
    prep = prepared(nan_scenario())
    S, D = prep.S, per_column(prep.S)
    y = np.array([0.5, x12, x21, 0.2, 0.1, -0.1, 0.3, 0.05])
    *_, bad, _ = lsoda_jacobian(mod, S, y)
    _, calls1, _, bad1, _ = lsoda_jacobian(mod, D, y)
    assert bad[0] >= 0 and bad.tobytes() == bad1.tobytes()
    assert calls1 == (1 if x12 == 0.0 else 2) + 1  # the old count: up to the bad column
    W, ft, _ = ros_jacobian(mod, S, y)
    W1, ft1, _ = ros_jacobian(mod, D, y)
    assert W.tobytes() == W1.tobytes() and ft.tobytes() == ft1.tobytes()
    assert np.isfinite(W).all()


@pytest.mark.parametrize("method", ["LSODA", "ROS34PW2"])
def test_whole_runs_equal_the_column_by_column_ones(method, request):
    """Example 2 at rtol 1e-6: the same steps and signals bit for bit, ``n - colours`` (18 - 8)
    fewer calls per Jacobian (measured: LSODA 2,310 -> 1,630 calls, 68 Jacobians)."""
    sc = load_scenario("example2")
    ours = simulate(sc, method=method, **TOL)
    request.getfixturevalue("uncoloured")
    old = simulate(sc, method=method, **TOL)
    assert ours.ok and old.ok
    for k in ("steps", "rejected", "jacobians", "switches"):
        assert ours.stats.get(k) == old.stats.get(k), k
    for name in ours.names:
        assert ours[name].tobytes() == old[name].tobytes(), name
    saved = old.stats["nfev"] - ours.stats["nfev"]
    if method == "LSODA":
        assert saved == ours.stats["jacobians"] * (18 - 8)
    else:  # ROS34PW2 does not report its Jacobians: a whole number of them
        assert saved > 0 and saved % (18 - 8) == 0


def test_nonfinite_run_ends_as_the_column_by_column_one(request):
    """The overflowing loop (tests/data/diverging.toml's failing gain, no divergence bound):
    the same failure row and steps; the calls differ by the skipped columns only (this run
    stays with Adams: a failing Jacobian column is the direct test above)."""
    data = load_scenario(Path(__file__).resolve().parents[1] / "data" / "diverging.toml")
    kw = {**TOL, "method": "LSODA", "horizon": 600.0, "output_step": 1.0}
    ours = simulate(data, **kw, divergence_bound=1e308)
    request.getfixturevalue("uncoloured")
    old = simulate(data, **kw, divergence_bound=1e308)
    assert ours.status == old.status == "nonfinite"
    assert ours.failure == old.failure
    assert ours.stats["steps"] == old.stats["steps"]
    jacobians = ours.stats["jacobians"]
    assert jacobians == old.stats["jacobians"]
    n, colours = 4 + 4, n_colours(prepared(data).S)
    assert ours.stats["nfev"] == old.stats["nfev"] - jacobians * (n - colours)


@pytest.mark.slow
def test_batch_runs_equal_the_column_by_column_ones(request):
    """A batch rebuilds ``S`` per run (``sim.compiled.run_batch``): it carries the colouring."""
    var = [{}, {"x0_scale": 0.5}, {"x0_scale": 1.3}]
    ours = simulate_batch("example2", var, method="LSODA", rtol=1e-6, atol=1e-9)
    request.getfixturevalue("uncoloured")
    old = simulate_batch("example2", var, method="LSODA", rtol=1e-6, atol=1e-9)
    for a, b in zip(ours, old, strict=True):
        assert a["subsystems"] == b["subsystems"]
        assert a["stats"]["steps"] == b["stats"]["steps"]
        assert a["stats"]["nfev"] < b["stats"]["nfev"]
