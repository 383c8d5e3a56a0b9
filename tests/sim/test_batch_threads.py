"""The threads of a compiled batch (``sim.compiled.run_batch``): runs taken one at a time, a
failing run stops the others taking new ones, every finished run counted; the engine's entry
points release the GIL (without it the threads would run one after another)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from resilient_dsc.sim._fast.contract import (
    BI_NFEV,
    BI_STATUS,
    C_NFEV,
    C_STATUS,
    CARRY_SIZE,
    METRICS_SIZE,
    ST_OK,
)
from resilient_dsc.sim._fast.system import Layout, System
from resilient_dsc.sim.compiled import Prepared, run_batch
from resilient_dsc.sim.options import SolverOptions


class FakeEngine:
    """The engine module's entry points as plain Python: run ``r`` (its x0[0]) sleeps
    ``x0[1]`` seconds and reports ``10 r`` RHS calls; the run whose x0[0] is ``fail`` raises."""

    def __init__(self, fail=None):
        self.fail = fail
        self.taken: list[int] = []
        self.threads: set[int] = set()

    def _window_rows(self, t_grid, window):
        return 4

    def new_record(self, *args):
        return SimpleNamespace()

    def initial_state(self, S, x0, t0):
        return np.array(x0, dtype=float)

    def new_carry(self, X0, S, tab):
        return np.zeros(CARRY_SIZE), X0.copy(), np.zeros(1)

    def integrate_carry(self, S, t_grid, rec, C, Y, F, t_stop, *rest):
        r = int(Y[0])
        self.taken.append(r)
        self.threads.add(threading.get_ident())
        if r == self.fail:
            raise RuntimeError(f"run {r} broke")
        time.sleep(Y[1])
        C[C_STATUS] = ST_OK
        C[C_NFEV] = 10 * r

    def finish_metrics(self, rec, rows, ok, Y, si, window, out):
        out[:] = Y[0]


def prepared(engine) -> Prepared:
    arrays = {name: np.zeros(1) for name in System._fields}
    S = System(**arrays)
    layout = Layout(np.zeros((1, 6), dtype=np.int64), 2, 1)
    return Prepared(SimpleNamespace(module=engine), layout, S, np.zeros(2))


def batch(engine, x0s, workers, done=None):
    R = len(x0s)
    opts = SolverOptions(method="RK45")
    return run_batch(
        prepared(engine),
        opts,
        np.array(x0s, dtype=float),
        np.zeros((R, 1)),
        np.zeros((R, 1, 4)),
        np.linspace(0.0, 1.0, 5),
        workers,
        done,
    )


def test_every_run_is_taken_once_and_its_row_filled_in_order():
    engine = FakeEngine()
    counts = []
    metrics, info = batch(engine, [[r, 0.0] for r in range(20)], 2, counts.append)
    assert sorted(engine.taken) == list(range(20))
    assert metrics.shape == (20, 1, METRICS_SIZE)
    assert metrics[:, 0, 0].tolist() == list(range(20))
    assert info[:, BI_NFEV].tolist() == [10.0 * r for r in range(20)]
    assert (info[:, BI_STATUS] == ST_OK).all()
    assert sorted(counts) == list(range(1, 21))


def test_a_slow_run_holds_one_thread_while_the_other_takes_the_rest():
    engine = FakeEngine()
    runs = [[0, 0.6]] + [[r, 0.01] for r in range(1, 11)]
    batch(engine, runs, 2)
    assert engine.taken[0] == 0 and engine.taken[-1] != 0  # run 0 still running at the end
    assert len(engine.threads) == 2


def test_a_failing_run_is_raised_and_stops_new_runs_being_taken():
    engine = FakeEngine(fail=0)
    runs = [[r, 0.02] for r in range(40)]
    with pytest.raises(RuntimeError, match="run 0 broke"):
        batch(engine, runs, 2)
    assert len(engine.taken) < 10  # the other thread stopped after its current run


def test_an_empty_batch_returns_empty_tables():
    metrics, info = batch(FakeEngine(), np.zeros((0, 2)), 2)
    assert metrics.shape[0] == 0 and info.shape[0] == 0


def test_the_engine_entry_points_release_the_gil():
    from resilient_dsc.sim._fast.modules import engine_module

    mod = engine_module()
    for name in ("integrate_carry", "rosenbrock_carry", "lsoda_carry", "initial_state"):
        assert getattr(mod, name).targetoptions.get("nogil") is True, name
