"""Fuzz of the tune-spec reader (``resilient_dsc.tuning.spec``): every input is a
:class:`TuneSpec` or a one-line ``InputError`` (mutated spec trees, random or byte-edited
spec files). Skipped where the tune feature is not installed."""

from __future__ import annotations

import tomllib

import pytest
import tomlkit
from fuzz._fuzz import FAST, REPO, SLOW, check_outcome, mutated, mutated_bytes
from hypothesis import given

tune_spec = pytest.importorskip("resilient_dsc.tuning.spec")

FILES = sorted(p for p in (REPO / "tuning").glob("*.toml") if not p.name.startswith("falsify_"))
BASES = [tomllib.loads(p.read_text()) for p in FILES]
BYTES = [p.read_bytes() for p in FILES]
if not BASES:
    pytest.skip("no tuning/*.toml spec to start from", allow_module_level=True)


def check_tree(tree) -> None:
    check_outcome(
        "tune_spec_from_dict",
        lambda: tune_spec.tune_spec_from_dict(tree, source="tune.toml"),
        "tune.toml",
        tune_spec.TuneSpec,
    )


def check_file(folder, data: bytes) -> None:
    path = folder / "tune.toml"
    path.write_bytes(data)
    check_outcome(
        "load_tune_spec(file)",
        lambda: tune_spec.load_tune_spec(path),
        str(path),
        tune_spec.TuneSpec,
    )


def test_bases_are_valid():
    for tree in BASES:
        assert isinstance(
            tune_spec.tune_spec_from_dict(tree, source="tune.toml"), tune_spec.TuneSpec
        )


@FAST
@given(mutated(BASES))
def test_tune_tree(tree):
    check_tree(tree)


@FAST
@given(mutated_bytes(BYTES))
def test_tune_bytes(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("t"), data)


@pytest.mark.slow
@SLOW
@given(mutated(BASES, max_mutations=5))
def test_tune_tree_slow(tree):
    check_tree(tree)


@pytest.mark.slow
@SLOW
@given(mutated_bytes(BYTES))
def test_tune_bytes_slow(tmp_path_factory, data):
    check_file(tmp_path_factory.mktemp("t"), data)


@pytest.mark.parametrize("scenario", ["x" * 5000, "[" * 300 + "example1", "a\u0000b.toml"])
def test_hostile_scenario_names_in_a_file(tmp_path, scenario):
    """The scenario path is resolved against the spec's folder: names the OS refuses."""
    tree = dict(BASES[0], scenario=scenario)
    text = tomlkit.dumps(tree)
    check_file(tmp_path, text.encode())
