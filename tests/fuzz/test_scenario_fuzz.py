"""Fuzz of the scenario loader: every input is a :class:`Scenario` or a one-line ``InputError``.

Inputs: the shipped/test scenarios as TOML trees with random edits (wrong types, missing and
extra keys, NaN/inf/huge numbers, empty lists, deep nesting, long strings), the same trees
written back to a file with tomlkit, and random or byte-edited file contents.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import tomlkit
from fuzz._fuzz import (
    FAST,
    FAST_EXAMPLES,
    SLOW,
    check_outcome,
    mutated,
    mutated_bytes,
    scenario_bases,
    shipped_bytes,
)
from hypothesis import assume, given, settings

from resilient_dsc.scenarios import Scenario, load_scenario, scenario_from_dict
from resilient_dsc.scenarios.schema import one_line

BASES = scenario_bases()
BYTES = shipped_bytes()


def _valid(s: Scenario) -> None:
    """What a loaded scenario guarantees to the simulator."""
    assert s.N >= 1 and all(n >= 2 for n in s.orders)
    assert math.isfinite(s.horizon) and s.horizon > 0
    assert 0 < s.output_step <= s.horizon
    for sub in s.subsystems:
        assert len(sub.model.x0) == len(sub.model.psi) == sub.model.n
        assert all(math.isfinite(v) for v in sub.model.x0)


def check_tree(tree) -> None:
    s = check_outcome(
        "scenario_from_dict",
        lambda: scenario_from_dict(tree, source="fuzz.toml"),
        "fuzz.toml",
        Scenario,
    )
    if s is not None:
        _valid(s)


def check_file(tmp_path, data: bytes) -> None:
    path = tmp_path / "fuzz.toml"
    path.write_bytes(data)
    s = check_outcome("load_scenario(file)", lambda: load_scenario(path), str(path), Scenario)
    if s is not None:
        _valid(s)


def _dump(tree) -> bytes:
    try:
        return tomlkit.dumps(tree).encode("utf-8", "surrogatepass")
    except Exception:  # a tree TOML cannot hold (None, deep nesting, ...): not a file input
        assume(False)


def test_bases_are_valid():
    for tree in BASES:
        _valid(scenario_from_dict(tree, source="fuzz.toml"))


@FAST
@given(mutated(BASES))
def test_scenario_tree(tree):
    check_tree(tree)


@settings(FAST, max_examples=FAST_EXAMPLES // 2)  # tomlkit's writer is the slow part
@given(mutated(BASES, max_mutations=2))
def test_scenario_tree_file(tmp_path_factory, tree):
    check_file(tmp_path_factory.mktemp("f"), _dump(tree))


@FAST
@given(mutated_bytes(BYTES))
def test_scenario_bytes(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("b"), data)


@pytest.mark.slow
@SLOW
@given(mutated(BASES, max_mutations=5))
def test_scenario_tree_slow(tree):
    check_tree(tree)


@pytest.mark.slow
@SLOW
@given(mutated_bytes(BYTES))
def test_scenario_bytes_slow(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("b"), data)


@pytest.mark.parametrize(
    "name",
    [
        "",
        " ",
        "example3",
        "ring:",
        "ring:-1",
        "ring:1",
        "ring:1e3",
        "ring:" + "9" * 5000,
        "ring:99999999999",
        "ring:\x00",
        "nonexistent.toml",
        "/",
        ".",
        "a\nb.toml",
        "x" * 5000,
        "x" * 5000 + ".toml",
        "a\x00b",
        "a\x00b.toml",
    ],
)
def test_scenario_names(name):
    """A scenario argument (shipped name, ``ring:N``, path) that is not a scenario."""
    source = name if name.startswith("ring:") or name == "example3" else str(Path(name))
    source = one_line(source, 200)  # how the message shows it: escaped, at most 200 characters
    check_outcome("load_scenario(name)", lambda: load_scenario(name), source, Scenario)
