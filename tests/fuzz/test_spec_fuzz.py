"""Fuzz of the sweep-spec reader: every input is a :class:`SweepSpec` or a one-line
``InputError`` (mutated spec trees and random or byte-edited spec files)."""

from __future__ import annotations

import math
import re

import pytest
from fuzz._fuzz import FAST, SLOW, check_outcome, mutated, mutated_bytes, spec_bases, spec_bytes
from hypothesis import given

from resilient_dsc.sweeps.spec import MAX_RUNS, SweepSpec, load_spec, spec_from_dict

BASES = spec_bases()
BYTES = spec_bytes()


def _valid(spec: SweepSpec) -> None:
    """What a validated spec guarantees to the planner."""
    assert spec.controllers and 1 <= spec.n_runs <= MAX_RUNS
    for name in spec.axis_names:
        assert re.fullmatch(
            r"phi_amplitude|phi_frequency|phi_phase|x0_scale|gain\.\w+(\[\d+\])?", name
        )
    for axis in spec.grid:
        assert axis.values and all(math.isfinite(v) for v in axis.values), axis
    for axis in spec.random:
        assert math.isfinite(axis.low) and math.isfinite(axis.high) and axis.low < axis.high


def check_tree(tree) -> None:
    spec = check_outcome(
        "sweep spec_from_dict",
        lambda: spec_from_dict(tree, source="spec.toml"),
        "spec.toml",
        SweepSpec,
    )
    if spec is not None:
        _valid(spec)


def check_file(folder, data: bytes) -> None:
    path = folder / "spec.toml"
    path.write_bytes(data)
    spec = check_outcome("sweep load_spec(file)", lambda: load_spec(path), str(path), SweepSpec)
    if spec is not None:
        _valid(spec)


def test_bases_are_valid():
    for tree in BASES:
        _valid(spec_from_dict(tree, source="spec.toml"))


@FAST
@given(mutated(BASES))
def test_spec_tree(tree):
    check_tree(tree)


@FAST
@given(mutated_bytes(BYTES))
def test_spec_bytes(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("s"), data)


@pytest.mark.parametrize(
    "grid",
    [
        {"phi_amplitude": {"start": 0.0, "stop": 0.9, "num": 10**12}, "phi_frequency": 1.0},
        {
            "phi_amplitude": {"values": [0.1]},
            "phi_frequency": {"start": 0, "stop": 1, "num": 2**63},
        },
        {
            "phi_phase": {"start": -1e308, "stop": 1e308, "num": 3},
            "phi_amplitude": 0.1,
            "phi_frequency": 1.0,
        },
        {"x0_scale": {"start": 1e-300, "stop": 1e308, "num": 5, "scale": "log"}},
        {"gain.D\n": 2.0},
    ],
)
def test_hostile_grids(grid):
    check_tree({"scenario": "example2", "stable_bound": 0.1, "grid": grid})


@pytest.mark.parametrize("scenario", ["x" * 5000, "[" * 300 + "example1", "a\x00b.toml"])
def test_hostile_scenario_names_in_a_file(tmp_path, scenario):
    """The scenario path is resolved against the spec's folder: names the OS refuses."""
    quoted = scenario.replace(chr(0), "\\u0000")  # TOML's escape for a NUL character
    check_file(tmp_path, f'scenario = "{quoted}"\nstable_bound = 0.1\n'.encode())


@pytest.mark.slow
@SLOW
@given(mutated(BASES, max_mutations=5))
def test_spec_tree_slow(tree):
    check_tree(tree)


@pytest.mark.slow
@SLOW
@given(mutated_bytes(BYTES))
def test_spec_bytes_slow(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("s"), data)
