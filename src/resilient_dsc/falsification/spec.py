"""Falsification specification: TOML data -> validated, frozen :class:`FalsifySpec`.

A spec names a scenario (shipped name, scenario file or a ``tuned.toml``), optionally a
controller override and gain overrides, the search box (the ``[uncertainty]`` axes of tune
specs, each distribution read as the interval to search) and the requirement to falsify::

    scenario = "example2"
    controller = "domination"        # optional: default every subsystem's own controller
    horizon = 20.0
    trials = 200
    seed = 1
    sampler = "tpe"                  # tpe (default) | cmaes (with restarts) | random
    [gains]                          # optional overrides, as the [free] names of tune specs
    L = 3.0
    [uncertainty]
    phi_amplitude = {uniform = [0.0, 0.9]}
    phi_frequency = {loguniform = [0.2, 20.0]}
    phi_phase = {uniform = [0.0, 6.283185307179586]}
    [violation]
    stable_bound = 0.1
    max_abs_u = 500.0                # optional
    stl = "always(abs(u2) < 40)"     # optional: an STL formula (docs/requirements.md)

``[violation]`` needs ``stable_bound`` or ``stl`` (or both: the requirement is then their
conjunction, the shorthand read as its formula).

The file is data (read with :mod:`tomllib`, nothing evaluated). The ``[uncertainty]`` table
is read by the tune-spec reader (:func:`resilient_dsc.tuning.spec.uncertainty_axes`): the same
axes, distributions and messages; its ``samples`` and ``seed`` keys, meaningful for a
training set, are accepted and ignored so a tune spec's table can be pasted as it is.
Every problem raises :class:`~resilient_dsc.errors.InputError` ``FILE: FIELD: what is wrong``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..scenarios.schema import CONTROLLER_TYPES, one_line, read_toml_file
from ..sweeps.spec import (
    GAIN_FIELDS,
    RandomAxis,
    bound_and_formula,
    number_field,
    relative_scenario,
)
from ..tuning.spec import (
    GAIN_PATTERN,
    MAX_TRIALS,
    Solver,
    count_field,
    header_fields,
    solver_of,
    uncertainty_axes,
)

SAMPLERS = ("tpe", "cmaes", "random")
DEFAULT_SAMPLER = "tpe"  #: measured on Example 2 / domination (docs/falsify.md)
_TOP = {
    "name",
    "scenario",
    "controller",
    "horizon",
    "trials",
    "seed",
    "sampler",
    "batch",
    "restarts",
    "method",
    "rtol",
    "atol",
    "max_nfev",
    "divergence_bound",
    "gains",
    "uncertainty",
    "violation",
}


@dataclass(frozen=True)
class Violation:
    """The requirement: ultimate bound below ``stable_bound``, optionally peak |u| <= max_abs_u,
    and/or an STL formula ``stl`` (all given: their conjunction)."""

    stable_bound: float | None
    max_abs_u: float | None = None
    stl: str | None = None

    def requirement(self, N: int):
        """The :class:`~resilient_dsc.requirements.Requirement` with ``stl`` (None without:
        the shorthand rule keeps its own measure, bit for bit)."""
        from ..requirements import combine, parse_requirement, shorthand

        if self.stl is None:
            return None
        return combine(parse_requirement(self.stl), shorthand(N, self.stable_bound, self.max_abs_u))


@dataclass(frozen=True)
class GainOverride:
    """One ``[gains]`` entry: ``field`` (entry ``index``, 1-based; None: every entry) = value."""

    name: str
    field: str
    index: int | None
    value: float


@dataclass(frozen=True)
class FalsifySpec:
    """A validated falsification problem (see the module docstring for the layout)."""

    name: str
    scenario: str
    controller: str | None  #: None: every subsystem's own controller
    horizon: float | None
    trials: int
    seed: int
    axes: tuple[RandomAxis, ...]  #: the search box (distribution bounds)
    violation: Violation
    gains: tuple[GainOverride, ...] = ()
    sampler: str = DEFAULT_SAMPLER
    batch: int = 8  #: trials asked together (the CMA-ES population), evaluated in one batch
    restarts: int = 4  #: CMA-ES restarts at most (IPOP: population doubles each restart)
    solver: Solver = Solver()
    source: str = "<dict>"

    def fingerprint(self) -> str:
        """What must match to resume a search: everything but ``trials`` and the source."""
        data = asdict(self)
        data.pop("trials")
        data.pop("source")
        if data["violation"]["stl"] is None:  # specs without a formula keep their fingerprint
            del data["violation"]["stl"]
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_falsify_spec(path: str | Path) -> FalsifySpec:
    """Read and validate a falsify spec file; a relative scenario path is relative to it."""
    path = Path(path)
    data = read_toml_file(path)
    spec = falsify_spec_from_dict(data, source=str(path), default_name=path.stem)
    return relative_scenario(spec, path)


def falsify_spec_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", default_name: str = "falsify"
) -> FalsifySpec:
    """Validate a parsed spec table (the TOML layout) into a :class:`FalsifySpec`."""

    def fail(fld: str, msg: str):  # one line whatever the keys hold
        raise InputError(f"{source}: {one_line(fld, 120)}: {one_line(msg)}")

    name, scenario, horizon = header_fields(data, _TOP, default_name, fail)
    controller = data.get("controller")
    if controller is not None and controller not in CONTROLLER_TYPES:
        fail("controller", f"must be one of {', '.join(CONTROLLER_TYPES)}, got {controller!r}")
    trials = count_field(data.get("trials", 200), "trials", fail, lo=1, hi=MAX_TRIALS)
    seed = count_field(data.get("seed", 0), "seed", fail, lo=0)
    sampler = data.get("sampler", DEFAULT_SAMPLER)
    if sampler not in SAMPLERS:
        fail("sampler", f"must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    batch = count_field(data.get("batch", 8), "batch", fail, lo=2, hi=256)
    restarts = count_field(data.get("restarts", 4), "restarts", fail, lo=0, hi=20)
    table = data.get("uncertainty")
    if not isinstance(table, Mapping):
        fail("uncertainty", "missing: a table of axes, e.g. phi_amplitude = {uniform = [0, 0.9]}")
    axes = uncertainty_axes(
        {k: v for k, v in table.items() if k not in ("samples", "seed")}, source, fail
    )
    return FalsifySpec(
        name=name.strip(),
        scenario=scenario.strip(),
        controller=controller,
        horizon=horizon,
        trials=trials,
        seed=seed,
        axes=axes,
        violation=violation_of(data.get("violation"), fail),
        gains=_gains(data.get("gains", {}), controller, fail),
        sampler=sampler,
        batch=batch,
        restarts=restarts,
        solver=solver_of(data, "", fail),
        source=source,
    )


def violation_of(value, fail) -> Violation:
    """The ``[violation]`` table: ``stable_bound`` and/or ``stl``, optional ``max_abs_u``."""
    if not isinstance(value, Mapping):
        fail("violation", "missing: a table with stable_bound or stl (and optional max_abs_u)")
    sb, mu, stl = bound_and_formula(
        value, "violation", fail, "the ultimate bound every run must stay below"
    )
    return Violation(sb, mu, stl)


def _gains(table, controller: str | None, fail) -> tuple[GainOverride, ...]:
    if not isinstance(table, Mapping):
        fail("gains", "must be a table: gain = value (e.g. rho = 1.2, alpha[1] = 1.8)")
    out: list[GainOverride] = []
    for key, value in table.items():
        fld = f"gains.{key}"
        m = GAIN_PATTERN.match(str(key))
        if not m or m.group(1) not in GAIN_FIELDS:
            fail(fld, f"unknown gain (known: {', '.join(GAIN_FIELDS)}; vector entry: alpha[1])")
        field, index = m.group(1), m.group(2)
        owners, vector = GAIN_FIELDS[field]
        if controller is not None and controller not in owners:
            fail(fld, f"gain {field!r} belongs to {', '.join(owners)}, not {controller}")
        if index is not None and not vector:
            fail(fld, f"gain {field!r} is a scalar; write {field} without [j]")
        if index is not None and int(index) < 1:
            fail(fld, "gain entries are 1-based: [1] is the first")
        v = number_field(value, fld, fail)
        if not v > 0 and field != "k":
            fail(fld, f"gains must be > 0, got {v}")
        out.append(GainOverride(str(key), field, None if index is None else int(index), v))
    return tuple(out)
