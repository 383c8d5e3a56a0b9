"""pendulum_ring (scenarios/ring.py): physics, sparsity, compiled vs reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from resilient_dsc import simulate
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.scenarios.ring import L_M, L_P, MASSES, SPRINGS, G, pendulum_ring
from resilient_dsc.sim._fast import codegen


def ring_psi2(x1: np.ndarray, N: int) -> np.ndarray:
    """psi_{i,2} of the ring written out independently (module docstring formula)."""
    S = np.sin(x1) * np.cos(x1)
    c = np.array([SPRINGS[i % 2] * L_P**2 / L_M**2 for i in range(N)])
    m = np.array([MASSES[i % 3] for i in range(N)])
    left, right = np.roll(np.arange(N), 1), np.roll(np.arange(N), -1)
    return G / L_M * np.sin(x1) + c[left] / m * (S[left] - S) + c / m * (S[right] - S)


def test_psi_is_the_ring_physics():
    N = 7
    sc = pendulum_ring(N, seed=1)
    assert sc.orders == (2,) * N
    rng = np.random.default_rng(0)
    x = rng.normal(size=2 * N)
    out = sc.plant.psi(0.3, x, np.zeros(N))
    assert np.allclose(out[0::2], 0.0)
    assert np.allclose(out[1::2], ring_psi2(x[0::2], N), rtol=1e-13, atol=1e-15)


def test_gains_and_bounds_generalise_example2():
    sc = pendulum_ring(6)
    g = sc.subsystems[1].controller
    assert (g.D, g.b, g.alpha, g.kappa, g.delta, g.rho, g.sigma) == (
        2.0,
        (2.0, 1.0),
        (4.0, 1.5),
        (0.01,),
        1.0,
        50.0,
        1e-5,
    )
    c0, c1 = SPRINGS[0] * L_P**2 / L_M**2, SPRINGS[1] * L_P**2 / L_M**2
    assert g.k == (0.0, pytest.approx(G / L_M + (c0 + c1) / MASSES[1]))
    assert sc.subsystems[0].model.x0 == (0.7, 0.0)


def test_phases_come_from_the_seed():
    a, b, c = pendulum_ring(5, seed=0), pendulum_ring(5, seed=0), pendulum_ring(5, seed=9)
    pa, _ = a.plant.phi(1.0)
    assert np.array_equal(pa, b.plant.phi(1.0)[0])
    assert not np.allclose(pa, c.plant.phi(1.0)[0])
    t = np.linspace(0, 20, 2001)
    lo = min(a.plant.phi(s)[0].min() for s in t)
    assert lo > 0  # A3: phi_i > 0


def test_interconnection_is_sparse_and_one_shape():
    N = 50
    sc = pendulum_ring(N)
    psi = codegen.psi_groups(sc.plant)
    phi = codegen.phi_groups(sc.plant)
    programs = [g for g in psi if g.kind == 0]  # besides: the trig table (sines, cosines)
    assert len(programs) == 2 and len(phi) == 1  # whatever N is
    coupled = next(g for g in programs if g.n_foreign == 2)
    assert len(coupled.ints) == N
    # member i reads exactly its own and its two neighbours' first states
    offs = sc.plant.offsets
    assert coupled.slots == ("_o1", "_f0", "_f1")
    for i, row in enumerate(coupled.ints):
        assert row[2:5] == [offs[i], offs[(i - 1) % N], offs[(i + 1) % N]]
    # the trig table: sin and cos of each x_{i,1}, once for all members
    assert sorted(len(g.ints) for g in psi if g.kind != 0) == [N, N]
    tables = codegen.tables(psi)
    assert tables.it.size < 20 * N  # linear in N: no N x N structure


def test_ring_registry_and_errors():
    sc = load_scenario("ring:4")
    assert sc.N == 4 and sc.name == "ring4"
    with pytest.raises(ValueError, match="N must be an integer >= 2"):
        pendulum_ring(1)
    with pytest.raises(ValueError, match="phi_amplitude must be in"):
        pendulum_ring(3, phi_amplitude=0.6)


def test_compiled_ring_agrees_with_reference():
    sc = pendulum_ring(5, seed=3)
    ref = simulate(sc, backend="reference", horizon=2.0)
    fast = simulate(sc, horizon=2.0, backend="compiled")
    assert ref.ok and fast.ok
    assert max(float(np.max(np.abs(fast[n] - ref[n]))) for n in ref.names) < 1e-6


def test_ring_metrics_only_run():
    from resilient_dsc.sim.batch import simulate_batch

    out = simulate_batch(
        pendulum_ring(200), [{}], horizon=2.0, method="RK45", rtol=1e-6, atol=1e-9
    )[0]
    assert out["status"] == "ok"
    assert len(out["subsystems"]) == 200
    assert all(math.isfinite(s["iae_x1"]) for s in out["subsystems"])


def test_trees_are_what_the_parser_makes_of_the_texts():
    """The ring builds its trees directly (fast for N = 10^4): they equal the parsed texts."""
    from resilient_dsc.expr import parse

    sc = pendulum_ring(5, seed=3, phi_amplitude=0.3)
    for i, spec in enumerate(sc.subsystems, 1):
        left, right = (i - 2) % 5 + 1, i % 5 + 1
        names = frozenset({f"x{i}_1", f"x{left}_1", f"x{right}_1"})
        assert spec.model.psi[1] == parse(spec.psi_text[1], names)
        assert spec.model.sensitivity == parse(spec.sensitivity_text, frozenset({"t"}))


def test_parallel_twins_are_bit_identical_to_the_serial_driver(monkeypatch):
    """Loops above PARALLEL_MIN_STATES run the parallel twins of the driver: their threads
    split only the loops over subsystems (each member writes its own entries), and the step
    loop's sums over states run in one order, so the run is the serial driver's to the bit,
    whatever the number of threads."""
    from resilient_dsc.sim import compiled

    sc = pendulum_ring(20, seed=2)
    kw = {"backend": "compiled", "method": "DOP853", "rtol": 1e-8, "atol": 1e-10, "horizon": 2.0}
    serial = simulate(sc, **kw)
    monkeypatch.setattr(compiled, "PARALLEL_MIN_STATES", 10)
    monkeypatch.setattr(compiled, "parallel_threads", lambda n: 2)  # even on one core
    par = simulate(sc, **kw)
    assert serial.stats["threads"] == 1 and par.stats["threads"] == 2
    assert serial.ok and par.ok
    assert par.stats["nfev"] == serial.stats["nfev"]
    np.testing.assert_array_equal(par.t, serial.t)
    assert par.names == serial.names
    for name in serial.names:
        np.testing.assert_array_equal(par[name], serial[name], err_msg=name)
    assert par.summary() == serial.summary()


def test_a_large_compiled_run_never_builds_the_python_plant():
    """The compiled path must not generate the reference path's Python functions of the plant
    (they are O(N) source lines per call site and cost minutes for N = 10^4)."""
    sc = pendulum_ring(100)
    r = simulate(sc, backend="compiled", method="RK45", rtol=1e-6, atol=1e-9, horizon=0.05)
    assert r.ok
    assert "_functions" not in vars(sc.plant)
