"""The benchmark scripts still run against the engine they measure (slow: each compiles its
timing loops; ``make test-all`` runs them)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_bench_rhs_times_every_part_of_example2(capsys):
    _load("bench_rhs").main(["example2"])
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.split(":")[0].strip() == "example2"
    for part in ("RHS", "outputs", "phi", "controllers", "psi", "chain"):
        assert part in line
