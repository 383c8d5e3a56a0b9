"""Sweep specification: TOML data -> validated, frozen :class:`SweepSpec`.

A spec names a scenario, the controllers to compare, run settings, a full-factorial
``[grid]`` and an optional Monte Carlo ``[random]`` table drawn on top of every grid point::

    scenario = "example2"
    controllers = ["proposed", "nonadaptive", "domination"]
    horizon = 20.0
    stable_bound = 0.05
    # requirement = "eventually[0:10](always(abs(x1_1) < 0.05))"   # optional STL formula
    [grid]
    phi_amplitude = {start = 0.0, stop = 0.95, num = 20}
    phi_frequency = {values = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]}
    [random]
    samples = 10
    seed = 7
    x0_scale = {uniform = [0.5, 1.5]}
    phi_phase = {uniform = [0.0, 6.283185307179586]}

Axes (see :data:`AXES` and :data:`GAIN_FIELDS`): ``phi_amplitude`` a and ``phi_frequency`` w
replace every phi_i(t) by ``1 + a sin(w t + p_i)``; ``phi_phase`` is p_i (one value for
every subsystem on the grid, one independent draw per subsystem in ``[random]``);
``x0_scale`` multiplies every x_i(0); ``gain.<field>`` sets a controller gain of every
subsystem (``gain.alpha[2]``: one entry of a vector gain, 1-based).

``requirement``: an STL formula (docs/requirements.md); a run is then ``stable`` iff it
holds (robustness >= 0; with ``stable_bound`` too: their conjunction), the results table
gets a ``robustness`` column and the maps are coloured by it. Without it, a run is
``stable`` iff ultimate_bound < ``stable_bound`` (then required).

The file is data: it is read with :mod:`tomllib`, every field is checked, nothing is
evaluated. Every problem raises :class:`~resilient_dsc.errors.InputError` reading
``FILE: FIELD: what is wrong`` before any worker starts.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..integrators import unknown_method
from ..scenarios.schema import CONTROLLER_TYPES, one_line, read_toml_file

#: plain axes: name -> one-line meaning (used in messages and docs)
AXES: dict[str, str] = {
    "phi_amplitude": "a in phi_i(t) = 1 + a*sin(w*t + p_i), 0 <= a < 1 (A3: phi_i > 0)",
    "phi_frequency": "w (rad/s) in phi_i(t) = 1 + a*sin(w*t + p_i), w >= 0",
    "phi_phase": "p_i (rad) in phi_i(t) = 1 + a*sin(w*t + p_i)",
    "x0_scale": "factor multiplying every initial state x_i(0), >= 0",
}

#: gain fields -> (controller types that have it, vector?) (control/gains.py)
GAIN_FIELDS: dict[str, tuple[tuple[str, ...], bool]] = {
    "D": (("proposed", "nonadaptive"), False),
    "b": (("proposed", "nonadaptive"), True),
    "alpha": (("proposed", "nonadaptive"), True),
    "kappa": (("proposed", "nonadaptive"), True),
    "delta": (("proposed", "nonadaptive"), False),
    "rho": (("proposed",), False),
    "sigma": (("proposed", "nonadaptive"), False),
    "k": (("proposed", "nonadaptive"), True),
    "L": (("domination",), False),
}

_GAIN_AXIS = re.compile(r"^gain\.([A-Za-z]+)(?:\[(\d+)\])?$")
_TOP_KEYS = {
    "name",
    "scenario",
    "controllers",
    "horizon",
    "output_step",
    "stable_bound",
    "requirement",
    "grid",
    "random",
    "backend",
    "method",
    "rtol",
    "atol",
    "max_step",
    "divergence_bound",
    "max_nfev",
    "batch_size",
}
BACKEND_CHOICES = ("auto", "reference", "compiled")
#: what a sweep's method must run on, per backend (registry capabilities): the reference
#: runs point by point, the compiled backend one compiled batch per task; ``auto`` any method
#: (the compiled probe fails over to the reference for a method the engine does not run)
SWEEP_NEEDS: dict[str, tuple[str, ...]] = {
    "auto": (),
    "reference": ("reference",),
    "compiled": ("batch",),
}
MAX_RUNS = 50_000_000  #: refuse specs beyond this many runs (a typo, not a study)


@dataclass(frozen=True)
class GridAxis:
    """One ``[grid]`` axis: its values in the order given."""

    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class RandomAxis:
    """One ``[random]`` axis: ``uniform`` or ``loguniform`` on ``[low, high]``."""

    name: str
    dist: str  #: "uniform" | "loguniform"
    low: float
    high: float


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: what to run, over which axes, with which settings."""

    name: str
    scenario: str  #: shipped name or path of a scenario ``.toml``
    controllers: tuple[str, ...]
    horizon: float | None  #: None: the scenario's horizon
    stable_bound: float | None  #: 'stable' = finished and max ultimate bound < this
    grid: tuple[GridAxis, ...] = ()
    random: tuple[RandomAxis, ...] = ()
    samples: int = 1  #: Monte Carlo draws per grid point (1 when no ``[random]``)
    seed: int = 0
    output_step: float | None = None
    backend: str = "auto"
    solver: tuple[tuple[str, Any], ...] = ()  #: method, rtol, atol, max_step overrides
    divergence_bound: float = 1e6
    max_nfev: int | None = None
    batch_size: int | None = None  #: (run, controller) pairs per task; None: automatic
    source: str = "<dict>"
    requirement: str | None = None  #: an STL formula: 'stable' = it holds (and stable_bound)

    def requirement_of(self, N: int):
        """The :class:`~resilient_dsc.requirements.Requirement` of the spec (None: no formula;
        the stable_bound rule keeps its own code path)."""
        from ..requirements import combine, parse_requirement, shorthand

        if self.requirement is None:
            return None
        return combine(parse_requirement(self.requirement), shorthand(N, self.stable_bound))

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Every axis, grid first then random, in spec order."""
        return tuple(a.name for a in self.grid) + tuple(a.name for a in self.random)

    @property
    def n_grid(self) -> int:
        return math.prod(len(a.values) for a in self.grid)

    @property
    def n_runs(self) -> int:
        return self.n_grid * self.samples

    @property
    def replaces_phi(self) -> bool:
        """True when the spec varies phi_i (else the scenario's own phi_i are kept)."""
        return any(n.startswith("phi_") for n in self.axis_names)

    def grid_values(self, name: str) -> tuple[float, ...] | None:
        for a in self.grid:
            if a.name == name:
                return a.values
        return None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file (TOML)."""
    path = Path(path)
    src = str(path)
    data = read_toml_file(path)
    spec = spec_from_dict(data, source=src, default_name=path.stem)
    return relative_scenario(spec, path)


def relative_scenario(spec, path: Path):
    """A scenario path in a spec file is relative to that file (unless it is a shipped name).

    ``spec`` is any frozen dataclass with a ``scenario`` field (sweep, tune, falsify specs).
    """
    from dataclasses import replace

    from ..scenarios.registry import SHIPPED

    s = spec.scenario
    if s in SHIPPED or s.startswith("ring:") or Path(s).is_absolute():
        return spec
    candidate = path.parent / s
    try:
        found = candidate.exists()
    except (OSError, ValueError):  # a name the OS refuses: loading it reports the error
        found = False
    return replace(spec, scenario=str(candidate)) if found else spec


def spec_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", default_name: str = "sweep"
) -> SweepSpec:
    """Validate a parsed spec table (the TOML layout) into a :class:`SweepSpec`."""

    def fail(fld: str, msg: str):  # one line whatever the keys hold (newlines, very long)
        raise InputError(f"{source}: {one_line(fld, 120)}: {one_line(msg)}")

    if not isinstance(data, Mapping):
        fail("file", "top level must be a table")
    for key in data:
        if key not in _TOP_KEYS:
            fail(key, f"unknown field (known: {', '.join(sorted(_TOP_KEYS))})")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        fail("name", f"must be a non-empty string, got {name!r}")
    scenario = data.get("scenario")
    if scenario is None:
        fail("scenario", "missing: a shipped name (example1, example2) or a .toml path")
    if not isinstance(scenario, str) or not scenario.strip():
        fail("scenario", f"must be a non-empty string, got {scenario!r}")
    controllers = _controllers(data.get("controllers", list(CONTROLLER_TYPES)), fail)
    horizon = data.get("horizon")
    if horizon is not None:
        horizon = positive_field(horizon, "horizon", fail)
    output_step = data.get("output_step")
    if output_step is not None:
        output_step = positive_field(output_step, "output_step", fail)
        if horizon is not None and output_step > horizon:
            fail("output_step", f"must be <= horizon = {horizon}, got {output_step}")
    from ..requirements import formula_field

    requirement = formula_field(data.get("requirement"), "requirement", fail)
    if "stable_bound" not in data and requirement is None:
        fail("stable_bound", "missing: a run is 'stable' if ultimate_bound < stable_bound")
    stable_bound = data.get("stable_bound")
    if stable_bound is not None:
        stable_bound = positive_field(stable_bound, "stable_bound", fail)
    backend = data.get("backend", "auto")
    if backend not in BACKEND_CHOICES:
        fail("backend", f"must be one of {', '.join(BACKEND_CHOICES)}, got {backend!r}")
    solver: dict[str, Any] = {}
    if "method" in data:
        bad = unknown_method(data["method"], *SWEEP_NEEDS[backend], what=f"backend {backend}")
        if bad:
            fail("method", bad)
        solver["method"] = data["method"]
    for key in ("rtol", "atol", "max_step"):
        if key in data:
            solver[key] = positive_field(data[key], key, fail)
    divergence_bound = positive_field(data.get("divergence_bound", 1e6), "divergence_bound", fail)
    max_nfev = data.get("max_nfev")
    if max_nfev is not None:
        max_nfev = _count(max_nfev, "max_nfev", fail, lo=1)
    batch_size = data.get("batch_size")
    if batch_size is not None:
        batch_size = _count(batch_size, "batch_size", fail, lo=1)

    grid_table = data.get("grid", {})
    if not isinstance(grid_table, Mapping):
        fail("grid", "must be a table of axis = {start, stop, num} or {values = [...]}")
    grid = tuple(_grid_axis(k, v, fail) for k, v in grid_table.items())
    random_table = data.get("random", {})
    if not isinstance(random_table, Mapping):
        fail("random", "must be a table with samples, seed and axis = {uniform = [lo, hi]}")
    samples, seed, random = 1, 0, ()
    if random_table:
        samples = _count(random_table.get("samples"), "random.samples", fail, lo=1)
        seed = _count(random_table.get("seed", 0), "random.seed", fail, lo=0)
        random = tuple(
            _random_axis(k, v, fail)
            for k, v in random_table.items()
            if k not in ("samples", "seed")
        )
        if not random:
            fail("random", "has samples but no axis: add e.g. x0_scale = {uniform = [0.5, 1.5]}")
    names = [a.name for a in grid] + [a.name for a in random]
    for n in names:
        if names.count(n) > 1:
            fail(f"random.{n}", "is also a [grid] axis: give each axis in one table only")
    phi = {"phi_amplitude", "phi_frequency"}
    if any(n.startswith("phi_") for n in names) and not phi <= set(names):
        missing = ", ".join(sorted(phi - set(names)))
        fail("grid", f"varying phi_i needs both phi_amplitude and phi_frequency; missing {missing}")
    for n in names:
        m = _GAIN_AXIS.match(n)
        if m:
            owners = GAIN_FIELDS[m.group(1)][0]
            if not set(owners) & set(controllers):
                where = "grid" if n in grid_table else "random"
                fail(
                    f"{where}.{n}",
                    f"gain {m.group(1)!r} belongs to {', '.join(owners)} but controllers = "
                    f"{list(controllers)}",
                )
    spec = SweepSpec(
        name=name.strip(),
        scenario=scenario.strip(),
        controllers=controllers,
        horizon=horizon,
        stable_bound=stable_bound,
        grid=grid,
        random=random,
        samples=samples,
        seed=seed,
        output_step=output_step,
        backend=backend,
        solver=tuple(sorted(solver.items())),
        divergence_bound=divergence_bound,
        max_nfev=max_nfev,
        batch_size=batch_size,
        source=source,
        requirement=requirement,
    )
    if spec.n_runs > MAX_RUNS:
        fail("grid", f"{spec.n_runs} runs exceed the limit of {MAX_RUNS}; split the sweep")
    return spec


# ----------------------------------------------------------------------------- fields
def _controllers(value, fail) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        fail("controllers", f"must be a non-empty list of {', '.join(CONTROLLER_TYPES)}")
    for c in value:
        if c not in CONTROLLER_TYPES:
            fail("controllers", f"must be from {', '.join(CONTROLLER_TYPES)}, got {c!r}")
    if len(set(value)) != len(value):
        fail("controllers", f"lists a controller twice: {value}")
    return tuple(value)


def number_field(value, fld: str, fail) -> float:
    """A finite number (bools refused); ``fail(fld, message)`` otherwise (also for tune specs)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(fld, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range (TOML allows any length)
        fail(fld, f"must be finite, got an integer of {len(str(abs(value)))} digits")
    if not math.isfinite(v):
        fail(fld, f"must be finite, got {v}")
    return v


def positive_field(value, fld: str, fail) -> float:
    """A finite number > 0; ``fail(fld, message)`` otherwise."""
    v = number_field(value, fld, fail)
    if not v > 0:
        fail(fld, f"must be > 0, got {v}")
    return v


def bound_and_formula(table: Mapping, name: str, fail, missing: str):
    """``(stable_bound, max_abs_u, stl)`` of a requirement table ``[name]`` (tune's
    ``[constraints]``, falsify's ``[violation]``): ``stable_bound`` or an STL formula ``stl``
    (or both), optional ``max_abs_u``; ``missing`` says what a missing ``stable_bound`` is."""
    from ..requirements import formula_field

    extra = sorted(set(table) - {"stable_bound", "max_abs_u", "stl"})
    if extra:
        fail(f"{name}.{extra[0]}", "unknown key (known: stable_bound, max_abs_u, stl)")
    stl = formula_field(table.get("stl"), f"{name}.stl", fail)
    if "stable_bound" not in table and stl is None:
        fail(f"{name}.stable_bound", f"missing: {missing} (or an STL formula, stl)")
    sb = table.get("stable_bound")
    sb = None if sb is None else positive_field(sb, f"{name}.stable_bound", fail)
    mu = table.get("max_abs_u")
    mu = None if mu is None else positive_field(mu, f"{name}.max_abs_u", fail)
    return sb, mu, stl


def _count(value, fld: str, fail, *, lo: int) -> int:
    if value is None:
        fail(fld, "missing: an integer")
    if isinstance(value, bool) or not isinstance(value, int):
        fail(fld, f"expected an integer, got {value!r}")
    if value < lo:
        fail(fld, f"must be >= {lo}, got {value}")
    return int(value)


def _axis_name(name: str, fld: str, fail) -> str:
    if name in AXES:
        return name
    m = _GAIN_AXIS.fullmatch(name)  # fullmatch: "$" would accept a trailing newline
    if m:
        fieldname, index = m.group(1), m.group(2)
        if fieldname not in GAIN_FIELDS:
            fail(fld, f"unknown gain {fieldname!r} (known: {', '.join(GAIN_FIELDS)})")
        if index is not None:
            if not GAIN_FIELDS[fieldname][1]:
                fail(fld, f"gain {fieldname!r} is a scalar; write gain.{fieldname} without [j]")
            if int(index) < 1:
                fail(fld, "gain entries are 1-based: [1] is the first")
        return name
    known = ", ".join([*AXES, "gain.<field>"])
    fail(fld, f"unknown axis (known: {known})")


def _check_value(name: str, v: float, fld: str, fail) -> None:
    """Per-axis range rules (gains are checked against the scenario in :mod:`.runs`)."""
    if name == "phi_amplitude" and not 0 <= v < 1:
        fail(
            fld,
            f"phi amplitude must be in [0, 1), got {v}: phi_i = 1 + a*sin(...) must stay > 0 "
            "(assumption A3)",
        )
    if name == "phi_frequency" and v < 0:
        fail(fld, f"phi frequency must be >= 0 rad/s, got {v}")
    if name == "x0_scale" and v < 0:
        fail(fld, f"x0 scale must be >= 0, got {v}")
    if name.startswith("gain.") and not v > 0:
        fail(fld, f"gains must be > 0, got {v}")


def _grid_axis(name: str, table, fail) -> GridAxis:
    fld = f"grid.{name}"
    _axis_name(name, fld, fail)
    if isinstance(table, int | float) and not isinstance(table, bool):
        table = {"values": [table]}
    if not isinstance(table, Mapping):
        fail(fld, "must be {start = ..., stop = ..., num = ...} or {values = [...]}")
    keys = set(table)
    if keys == {"values"}:
        raw = table["values"]
        if not isinstance(raw, list) or not raw:
            fail(f"{fld}.values", "must be a non-empty list of numbers")
        values = tuple(number_field(v, f"{fld}.values[{j}]", fail) for j, v in enumerate(raw, 1))
        if len(set(values)) != len(values):
            fail(f"{fld}.values", f"lists a value twice: {list(values)}")
    elif keys in ({"start", "stop", "num"}, {"start", "stop", "num", "scale"}):
        start = number_field(table["start"], f"{fld}.start", fail)
        stop = number_field(table["stop"], f"{fld}.stop", fail)
        num = _count(table["num"], f"{fld}.num", fail, lo=1)
        if num > MAX_RUNS:  # checked before numpy allocates num values
            fail(f"{fld}.num", f"{num} values exceed the limit of {MAX_RUNS} runs")
        scale = table.get("scale", "linear")
        if scale not in ("linear", "log"):
            fail(f"{fld}.scale", f"must be 'linear' or 'log', got {scale!r}")
        if num > 1 and not stop > start:
            fail(fld, f"needs start < stop for num = {num}, got start = {start}, stop = {stop}")
        if num == 1 and start != stop:
            fail(fld, f"num = 1 needs start == stop (got {start}, {stop}); or use values")
        if scale == "log" and not start > 0:
            fail(f"{fld}.start", f"a log scale needs start > 0, got {start}")
        values = _spaced(start, stop, num, scale)
        if not all(math.isfinite(v) for v in values):
            fail(fld, f"the spacing from {start} to {stop} overflows: use a smaller range")
    else:
        fail(fld, f"must have keys start, stop, num (optional scale) or values; got {sorted(keys)}")
    for j, v in enumerate(values, 1):
        _check_value(name, v, f"{fld}" if len(values) == 1 else f"{fld}[{j}]", fail)
    return GridAxis(name, values)


def _spaced(start: float, stop: float, num: int, scale: str) -> tuple[float, ...]:
    """``num`` values from start to stop inclusive, linear or logarithmic, 12 digits."""
    import numpy as np

    if num == 1:
        return (start,)
    with np.errstate(over="ignore", invalid="ignore"):  # non-finite spacing: refused by caller
        if scale == "log":
            vals = np.logspace(math.log10(start), math.log10(stop), num)
            vals[0], vals[-1] = start, stop
        else:
            vals = np.linspace(start, stop, num)
    # 12 significant digits: 0.39999999999999997 from linspace is the 0.4 the user meant
    return tuple(float(f"{v:.12g}") for v in vals)


def _random_axis(name: str, table, fail) -> RandomAxis:
    fld = f"random.{name}"
    _axis_name(name, fld, fail)
    if not isinstance(table, Mapping) or len(table) != 1:
        fail(fld, "must be {uniform = [low, high]} or {loguniform = [low, high]}")
    ((dist, bounds),) = table.items()
    if dist not in ("uniform", "loguniform"):
        fail(fld, f"unknown distribution {dist!r} (known: uniform, loguniform)")
    if not isinstance(bounds, list) or len(bounds) != 2:
        fail(f"{fld}.{dist}", f"must be [low, high], got {bounds!r}")
    low = number_field(bounds[0], f"{fld}.{dist}[1]", fail)
    high = number_field(bounds[1], f"{fld}.{dist}[2]", fail)
    if not high > low:
        fail(f"{fld}.{dist}", f"needs low < high, got [{low}, {high}]")
    if dist == "loguniform" and not low > 0:
        fail(f"{fld}.{dist}", f"loguniform needs low > 0, got {low}")
    _check_value(name, low, f"{fld}.{dist}[1]", fail)
    _check_value(name, high, f"{fld}.{dist}[2]", fail)
    return RandomAxis(name, dist, low, high)
