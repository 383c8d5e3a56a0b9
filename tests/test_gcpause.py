"""The collector pause around the building of large loops (resilient_dsc._gcpause)."""

import gc
import threading

import pytest

from resilient_dsc._gcpause import gc_paused


@pytest.fixture(autouse=True)
def _collector_on():
    was = gc.isenabled()
    gc.enable()
    yield
    if was:
        gc.enable()
    else:  # pragma: no cover - pytest runs with the collector on
        gc.disable()


def test_the_pause_nests_and_ends_with_the_outer_block():
    with gc_paused():
        assert not gc.isenabled()
        with gc_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # the inner block does not switch it back on
    assert gc.isenabled()


def test_a_collector_the_caller_switched_off_stays_off():
    gc.disable()
    with gc_paused():
        pass
    assert not gc.isenabled()


def test_an_exception_in_the_block_still_switches_it_back_on():
    with pytest.raises(RuntimeError, match="in the block"):
        with gc_paused():
            raise RuntimeError("in the block")
    assert gc.isenabled()


def test_as_a_decorator():
    @gc_paused()
    def inside():
        return gc.isenabled()

    assert inside() is False and gc.isenabled()


def test_overlapping_threads_switch_it_on_only_when_the_last_leaves():
    entered, release = threading.Event(), threading.Event()

    def worker():
        with gc_paused():
            entered.set()
            release.wait(10)

    th = threading.Thread(target=worker)
    with gc_paused():
        th.start()
        assert entered.wait(10)
    assert not gc.isenabled()  # the worker is still inside its block
    release.set()
    th.join(10)
    assert gc.isenabled()


def test_building_a_large_ring_runs_with_the_collector_paused(monkeypatch):
    """pendulum_ring builds under the pause (its trees hold no cycles to collect)."""
    from resilient_dsc.scenarios import ring

    seen = []
    real = ring.ProposedGains

    def spy(*a, **k):
        seen.append(gc.isenabled())
        return real(*a, **k)

    monkeypatch.setattr(ring, "ProposedGains", spy)
    ring.pendulum_ring(5)
    assert seen == [False] * 5 and gc.isenabled()
