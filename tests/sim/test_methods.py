"""The method registry (resilient_dsc/integrators.py): every reader agrees with it."""

from __future__ import annotations

from dataclasses import FrozenInstanceError
from pathlib import Path

import numpy as np
import pytest

from resilient_dsc import ScenarioError, load_scenario
from resilient_dsc.errors import InputError
from resilient_dsc.integrators import (
    REGISTRY,
    STEPPER_ENTRIES,
    check_dense_size,
    driver_entry,
    load_object,
    markdown_table,
    method_names,
    only_on,
    reference_solver,
)
from resilient_dsc.sim import COMPILED_METHODS, METHODS, SolverOptions
from resilient_dsc.sim.options import SOLVER_KEYS, solver_options

DOCS = Path(__file__).parents[2] / "docs" / "methods.md"


def test_capabilities_partition_the_registry():
    assert set(METHODS) == set(method_names("reference"))
    assert set(COMPILED_METHODS) == set(method_names("compiled")) == set(method_names("batch"))
    assert set(method_names()) == set(method_names("reference")) | set(COMPILED_METHODS)
    assert only_on("compiled") == ("ROS34PW2",) and set(only_on("reference")) == {"Radau", "BDF"}
    assert set(method_names("sampled")) == {"RK23", "RK45", "Tsit5", "DOP853"}
    assert set(method_names("dense_lu")) == {"ROS34PW2", "LSODA"}
    with pytest.raises(ValueError, match="capability must be one of"):
        method_names("fast")


def test_every_entry_resolves_on_its_backends():
    """Reference classes and compiled tableaux import; every stepper names all entry points."""
    from resilient_dsc.sim._fast.system import tableau

    for m in REGISTRY.values():
        if m.has("reference"):
            assert reference_solver(m.name) is load_object(m.reference)
        if m.compiled:
            assert len(tableau(m.name)) > 0
    names = {frozenset(e) for e in STEPPER_ENTRIES.values()}
    assert names == {frozenset(("new_carry", "integrate_carry"))}
    with pytest.raises(InputError, match="compiled backend only"):
        reference_solver("ROS34PW2")


def test_driver_entry_dispatches_by_stepper():
    class Module:
        def __getattr__(self, name):
            return name

    mod = Module()
    assert driver_entry(mod, "Tsit5", "integrate_carry", parallel=True) == "integrate_carry_par"
    assert driver_entry(mod, "ROS34PW2", "integrate_carry", parallel=True) == "rosenbrock_carry"
    assert driver_entry(mod, "ROS34PW2", "integrate_carry") == "rosenbrock_carry"
    assert driver_entry(mod, "LSODA", "new_carry") == "new_carry_lsoda"
    with pytest.raises(InputError, match="compiled backend runs"):
        driver_entry(mod, "Radau", "integrate_carry")


def test_dense_lu_limit_from_the_registry():
    check_dense_size("RK45", 10**6)
    check_dense_size("LSODA", 1000)
    with pytest.raises(InputError, match="up to 1000 states"):
        check_dense_size("ROS34PW2", 1001)


def test_stability_intervals_match_the_tableaux():
    """The registry's stability intervals (the automatic choice reads RK45's) are those of
    the explicit pairs' stability polynomials on the negative real axis, to 5%."""
    for name in ("RK23", "RK45", "Tsit5", "DOP853"):
        cls = load_object(REGISTRY[name].tableau)
        s = cls.n_stages
        A = np.zeros((s, s))
        A[:, : cls.A.shape[1]] = np.asarray(cls.A)[:s]
        b = np.asarray(cls.B)

        def growth(z, A=A, b=b, s=s):
            return abs(1 + z * b @ np.linalg.solve(np.eye(s) - z * A, np.ones(s)))

        zs = -np.linspace(1.0, 7.0, 601)
        edge = -zs[np.argmax([growth(z) > 1 for z in zs])]
        assert abs(edge - REGISTRY[name].stability) < 0.05 * edge, (name, edge)


def test_solver_options_is_one_frozen_value():
    opts = solver_options({"method": "RK45", "rtol": 1e-6}, rtol=1e-8, atol=None)
    assert (opts.method, opts.rtol, opts.atol) == ("RK45", 1e-8, 1e-13)
    assert tuple(vars(opts)) == SOLVER_KEYS
    with pytest.raises(FrozenInstanceError):
        opts.rtol = 1.0
    with pytest.raises(ValueError, match="Tsit5"):
        SolverOptions(method="Euler")


def test_scenario_solver_table_reads_the_registry(tmp_path):
    base = Path(load_scenario("example2").source).read_text()
    for method in ("Tsit5", "ROS34PW2"):
        path = tmp_path / f"{method}.toml"
        path.write_text(base + f'\n[solver]\nmethod = "{method}"\n')
        assert dict(load_scenario(path).solver)["method"] == method
    path.write_text(base + '\n[solver]\nmethod = "Euler"\n')
    with pytest.raises(ScenarioError, match="must be one of RK23, RK45, Tsit5") as info:
        load_scenario(path)
    assert info.value.field == "solver.method"


def test_sweep_spec_filters_by_its_backend():
    from resilient_dsc.sweeps.spec import spec_from_dict

    base = {
        "scenario": "example2",
        "controllers": ["proposed"],
        "horizon": 1.0,
        "stable_bound": 0.05,
        "grid": {"phi_amplitude": {"values": [0.1]}, "phi_frequency": {"values": [1.0]}},
    }
    for backend, ok, bad in (
        ("compiled", ("Tsit5", "ROS34PW2", "LSODA"), "Radau"),
        ("reference", ("Tsit5", "Radau", "LSODA"), "ROS34PW2"),
        ("auto", tuple(REGISTRY), "Euler"),
    ):
        for method in ok:
            spec = spec_from_dict({**base, "backend": backend, "method": method}, source="s")
            assert dict(spec.solver)["method"] == method
        with pytest.raises(InputError, match=f"method: must be one of .*backend {backend}"):
            spec_from_dict({**base, "backend": backend, "method": bad}, source="s")


def test_tune_and_falsify_specs_take_the_batch_methods():
    """tune and falsify read ``method`` with one reader (tune.spec.solver_of): the methods of
    the compiled batch, Tsit5 included; a reference-only method is refused."""
    from resilient_dsc.tuning.spec import solver_of

    def fail(field, message):
        raise InputError(f"{field}: {message}")

    for method in method_names("batch"):
        assert solver_of({"method": method}, "", fail).method == method
    with pytest.raises(InputError, match="method: must be one of .*Tsit5.*compiled batch"):
        solver_of({"method": "Radau"}, "", fail)


def test_docs_table_is_the_registry():
    text = DOCS.read_text()
    assert markdown_table() in text, "docs/methods.md: paste integrators.markdown_table()"


def test_run_method_choices_are_the_registry():
    from resilient_dsc.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    run = sub.choices["run"]
    method = next(a for a in run._actions if a.dest == "method")
    assert tuple(method.choices) == method_names()


def test_the_choice_rule_pieces():
    """sim/choice.py: the one rule simulate and simulate_batch take their method from."""
    from resilient_dsc.sim import choice

    opts = SolverOptions(method="RK45", rtol=1e-6)
    assert choice.explicit_choice(opts) == "RK45"
    assert choice.explicit_choice(SolverOptions(rtol=1e-9)) == "DOP853"
    assert choice.fallback("ROS34PW2", opts) == ("RK45", "ROS34PW2 needs the compiled backend")
    assert choice.fallback("Tsit5", opts) is None
    assert choice.probe_picks(100) == [0, 33, 66, 99]
    assert choice.probe_applies("RK45", "compiled", 64, False, [{}] * 64)
    assert not choice.probe_applies("RK45", "compiled", 64, False, [{"gains": {}}] * 64)
    assert not choice.probe_applies("Tsit5", "compiled", 64, False, [{}] * 64)
    won = choice.probe_verdict("RK45", "why", [100, 100], [80, 70])
    lost = choice.probe_verdict("RK45", "why", [100, 100], [80, None])
    assert won[0] == "LSODA" and "150 with LSODA" in won[1]
    assert lost == ("RK45", lost[1]) and lost[1].startswith("why; LSODA measured on 2 runs")
