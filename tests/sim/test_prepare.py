"""The system record of a run: read-only parts shared by identity, scratch new on every call."""

from __future__ import annotations

import dataclasses
import gc

import numpy as np
import pytest

from resilient_dsc import load_scenario, simulate
from resilient_dsc.sim import compiled
from resilient_dsc.sim.simulate import output_grid, resolve_gains

pytest.importorskip("numba")


def _plant_and_gains():
    sc = load_scenario("example2")
    return sc.plant, resolve_gains(sc, None)


def test_the_same_plant_and_gains_share_tables_layout_and_gain_vector():
    plant, gains = _plant_and_gains()
    a, b = compiled.prepare(plant, gains), compiled.prepare(plant, gains)
    assert a.plant is b.plant
    assert a.S.layout is b.S.layout
    assert a.S.controller_params is b.S.controller_params
    # the scratch a run writes is its own
    for field in ("stack", "hold", "phi_overrides"):
        assert getattr(a.S, field) is not getattr(b.S, field)


def test_equal_but_other_gains_get_their_own_vector_with_the_same_values():
    plant, gains = _plant_and_gains()
    a = compiled.prepare(plant, gains)
    copies = [dataclasses.replace(g) for g in gains]  # equal values, other objects
    b = compiled.prepare(plant, copies)
    assert b.S.controller_params is not a.S.controller_params
    np.testing.assert_array_equal(b.S.controller_params, a.S.controller_params)
    changed = [dataclasses.replace(gains[0], D=3.0), *gains[1:]]
    c = compiled.prepare(plant, changed)
    assert not np.array_equal(c.S.controller_params, a.S.controller_params)
    np.testing.assert_array_equal(c.S.controller_params, compiled.gain_array(changed))


def test_a_dead_gains_object_is_never_matched_by_a_new_one_at_its_address():
    plant, _ = _plant_and_gains()
    gains = [dataclasses.replace(g) for g in _plant_and_gains()[1]]
    compiled.prepare(plant, gains)
    key = (id(plant), *map(id, gains))
    refs, _ = compiled._STATIC_PARTS[key]
    del gains
    gc.collect()
    assert refs[1]() is None  # the entry cannot be returned for another object
    other = [dataclasses.replace(g, D=2.5) for g in _plant_and_gains()[1]]
    np.testing.assert_array_equal(
        compiled.prepare(plant, other).S.controller_params, compiled.gain_array(other)
    )


def test_the_memo_keeps_a_few_entries():
    plant, gains = _plant_and_gains()
    keep = []
    for k in range(3 * compiled._STATIC_PARTS_SIZE):
        g = [dataclasses.replace(x, sigma=1e-5 * (k + 1)) for x in gains]
        keep.append(g)
        compiled.prepare(plant, g)
    assert len(compiled._STATIC_PARTS) <= compiled._STATIC_PARTS_SIZE


def test_repeated_whole_calls_agree_bit_for_bit():
    kw = dict(backend="compiled", method="RK45", rtol=1e-6, atol=1e-9)
    a, b = simulate("example2", **kw), simulate("example2", **kw)
    for name in ("x1_1", "u2", "y3", "phi1", "Pihat2"):
        np.testing.assert_array_equal(a[name], b[name])
    assert a.stats["nfev"] == b.stats["nfev"]


def test_the_output_grid_is_a_new_array_every_call():
    g1 = output_grid(20.0, 0.01)
    g1[:] = -1.0  # a caller may write into its grid
    g2 = output_grid(20.0, 0.01)
    assert g2[0] == 0.0 and g2[-1] == 20.0 and g2.size == 2001
    assert g2.flags.writeable
    np.testing.assert_array_equal(output_grid(1.05, 0.1)[-2:], [1.0, 1.05])
