"""Tuning specification: TOML data -> validated, frozen :class:`TuneSpec`.

A spec names a scenario and controller, the gains to tune (``[free]``), the training
uncertainty set (``[uncertainty]``, the axes and distributions of sweep specs), the
objective and its risk measure, the constraints and a held-out ``[validation]`` set::

    scenario = "example2"
    controller = "proposed"
    horizon = 20.0
    trials = 300
    seed = 1
    [free]
    per_subsystem = false
    D = {low = 1.0, high = 10.0, log = true}
    "alpha[1]" = {low = 1.0, high = 30.0, log = true}
    [uncertainty]
    samples = 32
    phi_amplitude = {uniform = [0.0, 0.6]}
    phi_frequency = {loguniform = [0.5, 20.0]}
    [objective]
    minimize = {max_abs_u = 1.0, iae_x1 = 10.0}
    risk = "worst"
    [constraints]
    stable_bound = 0.05
    # stl = "eventually[0:5](always(abs(x1_1) < 0.02))"   # optional STL formula
    [validation]
    samples = 200
    seed = 1000

The file is data: it is read with :mod:`tomllib`, every field is checked, nothing is
evaluated. Every problem raises :class:`~resilient_dsc.errors.InputError` reading
``FILE: FIELD: what is wrong``. The ``[uncertainty]`` axes are validated by the sweep-spec
reader (:func:`resilient_dsc.sweeps.spec.spec_from_dict`), so both formats accept the same
distributions and ranges.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..integrators import unknown_method
from ..scenarios.schema import CONTROLLER_TYPES, one_line, read_toml_file
from ..sweeps.spec import (
    AXES,
    GAIN_FIELDS,
    RandomAxis,
    bound_and_formula,
    number_field,
    positive_field,
    relative_scenario,
    spec_from_dict,
)

#: per-run metrics an objective or constraint may name (max over subsystems)
METRICS: dict[str, str] = {
    "max_abs_u": "peak |u_i(t)| over the run",
    "iae_x1": "integral of |x_{i,1}(t)| over the run",
    "ultimate_bound": "max |x_{i,1}(t)| over the last 5 s",
    "settling_time": "last time |x_{i,1}| leaves the 0.02 band (horizon if never inside)",
}
SAMPLERS = ("tpe", "nsga2", "cmaes", "gp", "random")
_TOP = {
    "name",
    "scenario",
    "controller",
    "horizon",
    "trials",
    "seed",
    "sampler",
    "batch",
    "method",
    "rtol",
    "atol",
    "max_nfev",
    "divergence_bound",
    "free",
    "uncertainty",
    "objective",
    "constraints",
    "validation",
    "falsify",
}
GAIN_PATTERN = re.compile(r"^([A-Za-z]+)(?:\[(\d+)\])?$")
MAX_TRIALS = 100_000
MAX_SAMPLES = 100_000


@dataclass(frozen=True)
class FreeGain:
    """One tuned gain: ``field`` (entry ``index``, 1-based; None: every entry) in [low, high]."""

    name: str  #: as written, e.g. ``alpha[1]``
    field: str
    index: int | None
    low: float
    high: float
    log: bool = False


@dataclass(frozen=True)
class Solver:
    """Integrator settings of a phase (search or validation); None: the scenario's own."""

    method: str | None = None
    rtol: float | None = None
    atol: float | None = None
    max_nfev: int | None = None
    divergence_bound: float | None = None

    def kwargs(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}


@dataclass(frozen=True)
class FalsifyLoop:
    """The ``[falsify]`` table: after the search, falsify the chosen gains and retune.

    Each round runs ``trials`` falsifier trials (sampler ``sampler``) over the
    ``[uncertainty]`` box against the ``[constraints]``; when it finds violations, the
    ``add`` worst profiles join the training set and the study continues for
    ``retune_trials`` trials; the loop stops when a round finds nothing, or after ``rounds``
    retunes (the last gains are falsified once more, for the report).
    """

    rounds: int = 3
    trials: int = 64
    add: int = 4
    retune_trials: int = 64
    sampler: str = "tpe"


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning problem (see the module docstring for the layout)."""

    name: str
    scenario: str  #: shipped name or path of a scenario ``.toml``
    controller: str
    horizon: float | None
    trials: int
    seed: int
    free: tuple[FreeGain, ...]
    per_subsystem: bool
    axes: tuple[RandomAxis, ...]  #: the uncertainty axes (sweep distributions)
    samples: int  #: training profiles
    training_seed: int
    minimize: tuple[tuple[str, float], ...]  #: (metric, weight); several: see ``pareto``
    pareto: bool  #: multi-objective: one objective per metric (a Pareto front)
    risk: str  #: "worst" | "mean" | "cvar"
    cvar_alpha: float | None
    stable_bound: float | None  #: None: only the STL formula ``stl`` constrains
    max_abs_u: float | None
    validation_samples: int
    validation_seed: int
    validation_suggest: bool = True  #: also validate the gains of ``check --suggest``
    sampler: str = "tpe"
    batch: int = 8  #: trials asked together, evaluated in parallel, told in order
    solver: Solver = Solver()
    validation_solver: Solver = Solver()
    falsify: FalsifyLoop | None = None  #: close the loop with the falsifier (None: off)
    source: str = "<dict>"
    stl: str | None = None  #: [constraints] stl: an STL formula every training run must meet

    def requirement(self, N: int):
        """The :class:`~resilient_dsc.requirements.Requirement` of the constraints when an STL
        formula is given (conjoined with the shorthands given); None: the shorthands alone."""
        from ..requirements import combine, parse_requirement, shorthand

        if self.stl is None:
            return None
        return combine(parse_requirement(self.stl), shorthand(N, self.stable_bound, self.max_abs_u))

    @property
    def risk_label(self) -> str:
        return f"cvar:{self.cvar_alpha:g}" if self.risk == "cvar" else self.risk

    @property
    def objective_names(self) -> tuple[str, ...]:
        if self.pareto:
            return tuple(m for m, _ in self.minimize)
        return ("+".join(f"{w:g}*{m}" for m, w in self.minimize),)

    def fingerprint(self) -> str:
        """What must match to resume a study: everything but ``trials`` and validation."""
        data = asdict(self)
        for key in (
            "trials",
            "validation_samples",
            "validation_seed",
            "validation_suggest",
            "validation_solver",
            "falsify",
        ):
            data.pop(key)
        data.pop("source")
        if data["stl"] is None:  # specs without a formula keep their fingerprint
            data.pop("stl")
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_tune_spec(path: str | Path) -> TuneSpec:
    """Read and validate a tuning spec file (TOML); a relative scenario path is relative to it."""
    path = Path(path)
    src = str(path)
    data = read_toml_file(path)
    return relative_scenario(tune_spec_from_dict(data, source=src, default_name=path.stem), path)


def tune_spec_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", default_name: str = "tune"
) -> TuneSpec:
    """Validate a parsed spec table (the TOML layout) into a :class:`TuneSpec`."""

    def fail(fld: str, msg: str):  # one line whatever the keys hold (newlines, very long)
        raise InputError(f"{source}: {one_line(fld, 120)}: {one_line(msg)}")

    name, scenario, horizon = header_fields(data, _TOP, default_name, fail)
    controller = data.get("controller", "proposed")
    if controller not in CONTROLLER_TYPES:
        fail("controller", f"must be one of {', '.join(CONTROLLER_TYPES)}, got {controller!r}")
    trials = count_field(data.get("trials"), "trials", fail, lo=1, hi=MAX_TRIALS)
    seed = count_field(data.get("seed", 0), "seed", fail, lo=0)
    sampler = data.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        fail("sampler", f"must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    batch = count_field(data.get("batch", 8), "batch", fail, lo=1, hi=1024)
    solver = solver_of(data, "", fail)

    free, per_subsystem = _free(data.get("free"), controller, fail)
    axes, samples, training_seed = _uncertainty(data.get("uncertainty"), seed, source, fail)
    minimize, pareto, risk, alpha = _objective(data.get("objective"), fail)
    stable_bound, max_abs_u, stl = _constraints(data.get("constraints"), fail)
    v_samples, v_seed, v_suggest, v_solver = _validation(
        data.get("validation", {}), training_seed, fail
    )
    if sampler == "cmaes" and pareto:
        fail("sampler", "cmaes is single-objective; use nsga2 or tpe for a Pareto front")
    if sampler == "cmaes" and len(free) * (3 if per_subsystem else 1) < 2:
        fail("sampler", "cmaes needs at least 2 free parameters")
    return TuneSpec(
        name=name.strip(),
        scenario=scenario.strip(),
        controller=controller,
        horizon=horizon,
        trials=trials,
        seed=seed,
        free=free,
        per_subsystem=per_subsystem,
        axes=axes,
        samples=samples,
        training_seed=training_seed,
        minimize=minimize,
        pareto=pareto,
        risk=risk,
        cvar_alpha=alpha,
        stable_bound=stable_bound,
        max_abs_u=max_abs_u,
        validation_samples=v_samples,
        validation_seed=v_seed,
        validation_suggest=v_suggest,
        sampler=sampler,
        batch=batch,
        solver=solver,
        validation_solver=v_solver,
        falsify=_falsify_loop(data.get("falsify"), batch, fail),
        stl=stl,
        source=source,
    )


# ----------------------------------------------------------------------------- tables
def header_fields(data, known: set[str], default_name: str, fail) -> tuple[str, str, float | None]:
    """The top-level table's keys checked against ``known``; ``name``, ``scenario``, ``horizon``
    (> 5 s, the ultimate-bound window) of a tune or falsify spec."""
    if not isinstance(data, Mapping):
        fail("file", "top level must be a table")
    for key in data:
        if key not in known:
            fail(str(key), f"unknown field (known: {', '.join(sorted(known))})")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        fail("name", f"must be a non-empty string, got {name!r}")
    scenario = data.get("scenario")
    if scenario is None:
        fail("scenario", "missing: a shipped name (example1, example2) or a .toml path")
    if not isinstance(scenario, str) or not scenario.strip():
        fail("scenario", f"must be a non-empty string, got {scenario!r}")
    horizon = data.get("horizon")
    if horizon is not None:
        horizon = positive_field(horizon, "horizon", fail)
        if horizon <= 5.0:
            fail("horizon", f"must exceed the 5 s ultimate-bound window, got {horizon}")
    return name, scenario, horizon


def _table(value, fld: str, fail, what: str) -> Mapping:
    if value is None:
        fail(fld, f"missing: a [{fld}] table ({what})")
    if not isinstance(value, Mapping):
        fail(fld, f"must be a table ({what})")
    return value


def _free(value, controller: str, fail) -> tuple[tuple[FreeGain, ...], bool]:
    table = _table(value, "free", fail, "gain = {low = ..., high = ..., log = true}")
    per = table.get("per_subsystem", False)
    if not isinstance(per, bool):
        fail("free.per_subsystem", f"must be true or false, got {per!r}")
    out: list[FreeGain] = []
    seen: set[tuple[str, int | None]] = set()
    for key, bounds in table.items():
        if key == "per_subsystem":
            continue
        fld = f"free.{key}"
        m = GAIN_PATTERN.match(str(key))
        if not m or m.group(1) not in GAIN_FIELDS:
            fail(fld, f"unknown gain (known: {', '.join(GAIN_FIELDS)}; vector entry: alpha[1])")
        field, index = m.group(1), m.group(2)
        owners, vector = GAIN_FIELDS[field]
        if controller not in owners:
            fail(fld, f"gain {field!r} belongs to {', '.join(owners)}, not {controller}")
        if index is not None:
            if not vector:
                fail(fld, f"gain {field!r} is a scalar; write {field} without [j]")
            if int(index) < 1:
                fail(fld, "gain entries are 1-based: [1] is the first")
        idx = None if index is None else int(index)
        if (
            (field, idx) in seen
            or (field, None) in seen
            or (idx is None and any(f == field for f, _ in seen))
        ):
            fail(fld, f"overlaps another entry of gain {field!r}")
        seen.add((field, idx))
        if not isinstance(bounds, Mapping):
            fail(fld, "must be {low = ..., high = ..., log = true|false}")
        extra = sorted(set(bounds) - {"low", "high", "log"})
        if extra:
            fail(f"{fld}.{extra[0]}", "unknown key (known: low, high, log)")
        for k in ("low", "high"):
            if k not in bounds:
                fail(f"{fld}.{k}", "missing")
        low = number_field(bounds["low"], f"{fld}.low", fail)
        high = number_field(bounds["high"], f"{fld}.high", fail)
        log = bounds.get("log", False)
        if not isinstance(log, bool):
            fail(f"{fld}.log", f"must be true or false, got {log!r}")
        if not low > 0:
            fail(f"{fld}.low", f"gains must be > 0, got {low}")
        if not high > low:
            fail(fld, f"needs low < high, got low = {low}, high = {high}")
        out.append(FreeGain(str(key), field, idx, low, high, log))
    if not out:
        fail("free", "no gain to tune: add e.g. rho = {low = 0.1, high = 200.0, log = true}")
    return tuple(out), per


def _uncertainty(value, seed: int, source: str, fail):
    table = _table(value, "uncertainty", fail, "samples and axis = {uniform = [lo, hi]}")
    samples = count_field(table.get("samples"), "uncertainty.samples", fail, lo=1, hi=MAX_SAMPLES)
    t_seed = count_field(table.get("seed", seed), "uncertainty.seed", fail, lo=0)
    axes = {k: v for k, v in table.items() if k not in ("samples", "seed")}
    return uncertainty_axes(axes, source, fail), samples, t_seed


def uncertainty_axes(axes: Mapping, source: str, fail) -> tuple[RandomAxis, ...]:
    """The axes of an ``[uncertainty]`` table (without samples/seed), validated.

    The sweep-spec reader checks axes and distributions (so tune specs, falsify specs and
    sweep specs accept the same ones); its ``random.<axis>`` field names read
    ``uncertainty.<axis>`` here.
    """
    for k in axes:
        if k not in AXES:
            fail(f"uncertainty.{k}", f"unknown axis (known: {', '.join(AXES)})")
    if not axes:
        fail("uncertainty", "no axis: add e.g. x0_scale = {uniform = [0.5, 1.5]}")
    sine = {"phi_amplitude", "phi_frequency"}
    if any(k.startswith("phi_") for k in axes) and not sine <= set(axes):
        missing = sorted(sine - set(axes))[0]
        fail(
            f"uncertainty.{missing}",
            "missing: phi_i(t) = 1 + a sin(w t + p_i) needs both phi_amplitude and phi_frequency",
        )
    try:
        sweep = spec_from_dict(
            {"scenario": "tune", "stable_bound": 1.0, "random": {"samples": 1, **axes}},
            source=source,
        )
    except InputError as exc:
        raise InputError(_renamed(str(exc))) from None
    return sweep.random


def _renamed(message: str) -> str:
    """A sweep-reader message with its ``random``/``grid`` field names as ``uncertainty``."""
    return re.sub(r": (random|grid)(\.|:)", r": uncertainty\2", message, count=1)


def _objective(value, fail):
    table = _table(value, "objective", fail, 'minimize = {max_abs_u = 1.0} and risk = "worst"')
    extra = sorted(set(table) - {"minimize", "risk"})
    if extra:
        fail(f"objective.{extra[0]}", "unknown key (known: minimize, risk)")
    raw = table.get("minimize")
    pareto = False
    if isinstance(raw, str):
        minimize = ((raw, 1.0),)
    elif isinstance(raw, list):
        if len(raw) < 2 or not all(isinstance(m, str) for m in raw):
            fail("objective.minimize", "a list names 2+ metrics (a Pareto front)")
        if len(set(raw)) != len(raw):
            fail("objective.minimize", f"lists a metric twice: {raw}")
        minimize, pareto = tuple((m, 1.0) for m in raw), True
    elif isinstance(raw, Mapping) and raw:
        minimize = tuple(
            (str(m), positive_field(w, f"objective.minimize.{m}", fail)) for m, w in raw.items()
        )
    else:
        fail(
            "objective.minimize",
            "missing: a metric name, a table metric = weight, or a list of metrics (Pareto)",
        )
    for m, _ in minimize:
        if m not in METRICS:
            fail(f"objective.minimize.{m}", f"unknown metric (known: {', '.join(METRICS)})")
    risk = table.get("risk", "worst")
    alpha = None
    if not isinstance(risk, str):
        fail("objective.risk", f'must be "worst", "mean" or "cvar:ALPHA", got {risk!r}')
    if risk.startswith("cvar:"):
        try:
            alpha = float(risk[5:])
        except ValueError:
            fail("objective.risk", f"cvar:ALPHA needs a number ALPHA, got {risk!r}")
        if not 0 < alpha < 1:
            fail("objective.risk", f"cvar:ALPHA needs 0 < ALPHA < 1, got {alpha}")
        risk = "cvar"
    elif risk not in ("worst", "mean"):
        fail("objective.risk", f'must be "worst", "mean" or "cvar:ALPHA", got {risk!r}')
    return minimize, pareto, risk, alpha


def _constraints(value, fail):
    """``(stable_bound, max_abs_u, stl)``: ``stable_bound`` or an STL formula ``stl`` (or both,
    then their conjunction), optional ``max_abs_u``."""
    table = _table(value, "constraints", fail, "stable_bound = 0.05, optional max_abs_u")
    return bound_and_formula(table, "constraints", fail, "every training run must end below it")


def _validation(value, training_seed: int, fail):
    if not isinstance(value, Mapping):
        fail("validation", "must be a table with samples and seed")
    known = ("samples", "seed", "suggest", "method", "rtol", "atol", "max_nfev")
    extra = sorted(set(value) - set(known))
    if extra:
        fail(f"validation.{extra[0]}", f"unknown key (known: {', '.join(known)})")
    suggest = value.get("suggest", True)
    if not isinstance(suggest, bool):
        fail("validation.suggest", f"must be true or false, got {suggest!r}")
    samples = count_field(
        value.get("samples", 200), "validation.samples", fail, lo=1, hi=MAX_SAMPLES
    )
    seed = count_field(value.get("seed", training_seed + 1000), "validation.seed", fail, lo=0)
    if seed == training_seed:
        fail(
            "validation.seed",
            f"must differ from the training seed {training_seed}: the validation set is held out",
        )
    return samples, seed, suggest, solver_of(value, "validation.", fail)


def _falsify_loop(value, batch: int, fail) -> FalsifyLoop | None:
    if value is None:
        return None
    if not isinstance(value, Mapping):
        fail("falsify", "must be a table: rounds, trials, add (optional retune_trials, sampler)")
    known = ("rounds", "trials", "add", "retune_trials", "sampler")
    extra = sorted(set(value) - set(known))
    if extra:
        fail(f"falsify.{extra[0]}", f"unknown key (known: {', '.join(known)})")
    d = FalsifyLoop()
    rounds = count_field(value.get("rounds", d.rounds), "falsify.rounds", fail, lo=1, hi=50)
    trials = count_field(value.get("trials", d.trials), "falsify.trials", fail, lo=1, hi=MAX_TRIALS)
    add = count_field(value.get("add", d.add), "falsify.add", fail, lo=1, hi=1000)
    retune = count_field(
        value.get("retune_trials", max(d.retune_trials, batch)),
        "falsify.retune_trials",
        fail,
        lo=1,
        hi=MAX_TRIALS,
    )
    sampler = value.get("sampler", d.sampler)
    if sampler not in ("tpe", "cmaes", "random"):
        fail("falsify.sampler", f"must be one of tpe, cmaes, random, got {sampler!r}")
    return FalsifyLoop(rounds, trials, add, retune, sampler)


def solver_of(table: Mapping, prefix: str, fail) -> Solver:
    """The optional method/rtol/atol/max_nfev/divergence_bound fields of a table."""
    method = table.get("method")
    bad = None if method is None else unknown_method(method, "batch", what="the compiled batch's")
    if bad:  # tune and falsify run the compiled batch: every method it runs
        fail(f"{prefix}method", bad)
    rtol = table.get("rtol")
    atol = table.get("atol")
    rtol = None if rtol is None else positive_field(rtol, f"{prefix}rtol", fail)
    atol = None if atol is None else positive_field(atol, f"{prefix}atol", fail)
    max_nfev = table.get("max_nfev")
    if max_nfev is not None:
        max_nfev = count_field(max_nfev, f"{prefix}max_nfev", fail, lo=1)
    bound = table.get("divergence_bound")
    if bound is not None:
        bound = positive_field(bound, f"{prefix}divergence_bound", fail)
    return Solver(method, rtol, atol, max_nfev, bound)


# ----------------------------------------------------------------------------- scalars
def count_field(value, fld: str, fail, *, lo: int, hi: int | None = None) -> int:
    """An integer in [lo, hi] (bools refused); ``fail(fld, message)`` otherwise."""
    if value is None:
        fail(fld, "missing: an integer")
    if isinstance(value, bool) or not isinstance(value, int):
        fail(fld, f"expected an integer, got {value!r}")
    if value < lo:
        fail(fld, f"must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        fail(fld, f"must be <= {hi}, got {value}")
    return int(value)
