"""Scenario files: TOML data -> validated :class:`Scenario`.

Every problem is reported as :class:`ScenarioError` with the text ``FILE: FIELD: what is
wrong`` (fields 1-based, e.g. ``subsystems[2].controller.b``). Nothing in a file is executed:
expressions go through :mod:`resilient_dsc.expr`.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

from ..control.gains import DominationGains, GainError, Gains, ProposedGains
from ..errors import InputError
from ..expr import FUNCTIONS, Expr, ExpressionError, Num, parse
from ..fmuplant.spec import SUBSYSTEM_KEYS, parse_plant
from ..integrators import unknown_method
from ..model.plant import Plant, SubsystemModel, psi_hint, psi_variables

CONTROLLER_TYPES = ("proposed", "nonadaptive", "domination")

_TOP_KEYS = {
    "name",
    "description",
    "horizon",
    "output_step",
    "constants",
    "subsystems",
    "solver",
    "sample_period",
    "sensor",
    "actuator",  # real loop (resilient_dsc.realloop)
    "plant",  # a plant FMU (resilient_dsc.fmuplant)
}
#: keys whose tables a later layer reads (:func:`register_table_reader`)
_LATER_KEYS = {"sample_period", "sensor", "actuator", "fault"}
_SOLVER_KEYS = {"method", "rtol", "atol", "max_step", "divergence_bound"}
_SUB_KEYS = {"x0", "sensitivity", "psi", "controller", "name", "sensor", "actuator", "fault"}
_PROPOSED_KEYS = {"type", "D", "b", "alpha", "kappa", "delta", "rho", "sigma", "k", "xhat0"}
_CONTROLLER_KEYS = {
    "proposed": _PROPOSED_KEYS | {"Pihat0"},
    "nonadaptive": _PROPOSED_KEYS | {"Pihat0"},
    "domination": {"type", "L", "a", "c", "xhat0"},
}
_REQUIRED = {
    "proposed": ("D", "b", "alpha", "kappa", "delta", "rho", "sigma", "k"),
    "nonadaptive": ("D", "b", "alpha", "kappa", "delta", "sigma", "k"),
    "domination": (),
}
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = re.compile(r"^(t|x\d+_\d+|u\d+)$")


#: readers of tables a later layer owns (the real loop's ``sample_period``, ``[sensor]``,
#: ``[actuator]`` and the subsystems' ``fault`` tables): name -> (keys, reader). A reader
#: ``reader(data, subsystems, fail)`` returns a value whose ``active`` says whether to keep it
#: in ``Scenario.options[name]``. The layer registers its reader when imported (the package
#: root imports it), so this module imports nothing above it.
_TABLE_READERS: dict[str, tuple[frozenset[str], Any]] = {}


def register_table_reader(name: str, keys: set[str], reader) -> None:
    """Let ``reader`` read (and validate) the tables ``keys`` of every scenario loaded from
    now on, its value stored as ``Scenario.options[name]`` when active."""
    _TABLE_READERS[name] = (frozenset(keys), reader)


def _table_options(data: Mapping, subs: list, fail) -> tuple:
    """The registered readers' values (those active), in registration order."""
    used = set(data) | {k for s in subs for k in s}
    owned = set().union(*(keys for keys, _ in _TABLE_READERS.values()))
    for key in sorted(used & _LATER_KEYS - owned):
        raise RuntimeError(
            f"{key}: no reader of this table is registered (import resilient_dsc, which "
            "registers the real loop's)"
        )
    out = []
    for name, (_keys, reader) in _TABLE_READERS.items():
        value = reader(data, subs, fail)
        if value.active:
            out.append((name, value))
    return tuple(out)


def one_line(text: str, limit: int = 300) -> str:
    """``text`` safe for a one-line error message: control characters escaped (a TOML key may
    hold a newline), at most ``limit`` characters, never empty (``''``)."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text)[: limit + 1])
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text or "''"


class ScenarioError(InputError):
    """Bad scenario input: ``str(err)`` is ``FILE: FIELD: what is wrong`` (one line)."""

    def __init__(self, source: str, field: str, message: str):
        text = f"{one_line(source, 200)}: {one_line(field, 120)}: {one_line(message)}"
        super().__init__(text)
        self.source, self.field, self.message = source, field, message


@dataclass(frozen=True)
class SubsystemSpec:
    """One subsystem as the user wrote it: the model part and its local controller's gains."""

    model: SubsystemModel
    controller: Gains
    psi_text: tuple[str, ...] = ()
    sensitivity_text: str = ""


@dataclass(frozen=True)
class Scenario:
    """A closed-loop problem: plant (1) + one local controller per subsystem + run settings."""

    name: str
    subsystems: tuple[SubsystemSpec, ...]
    horizon: float = 20.0
    output_step: float = 0.01
    constants: tuple[tuple[str, float], ...] = ()
    description: str = ""
    source: str = "<python>"
    solver: tuple[tuple[str, Any], ...] = ()  #: integrator defaults of this scenario
    options: tuple[tuple[str, Any], ...] = field(default=(), compare=False)
    #: the plant as an FMU (:class:`resilient_dsc.fmuplant.FmuPlantSpec`, from ``[plant]``);
    #: None: the plant is the subsystems' psi expressions
    plant_fmu: Any = None

    @property
    def N(self) -> int:
        return len(self.subsystems)

    @property
    def orders(self) -> tuple[int, ...]:
        return tuple(s.model.n for s in self.subsystems)

    @cached_property
    def plant(self) -> Plant:
        if self.plant_fmu is not None:  # every expression-only path refuses an FMU plant here
            raise InputError(
                f"{self.source}: plant: the plant is the FMU {self.plant_fmu.name}; this needs "
                "the plant as psi expressions (docs/fmu-plant.md says what runs on an FMU)"
            )
        return Plant(tuple(s.model for s in self.subsystems))

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    def with_gains(self, gains: list[Gains] | tuple[Gains, ...]) -> Scenario:
        """A copy whose subsystem i uses controller ``gains[i-1]``."""
        subs = tuple(replace(s, controller=g) for s, g in zip(self.subsystems, gains, strict=True))
        return replace(self, subsystems=subs)

    def with_sensitivities(self, exprs: list[Expr]) -> Scenario:
        """A copy whose phi_i(t) are replaced (e.g. ``Num(1.0)`` for the nominal loop)."""
        subs = tuple(
            replace(s, model=replace(s.model, sensitivity=e), sensitivity_text="<replaced>")
            for s, e in zip(self.subsystems, exprs, strict=True)
        )
        return replace(self, subsystems=subs)

    def nominal(self) -> Scenario:
        """The same scenario with phi_i = 1 (ideal sensors)."""
        return self.with_sensitivities([Num(1.0)] * self.N)


# ----------------------------------------------------------------------------- loading
def load_toml(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    return scenario_from_dict(read_toml_file(path), source=str(path), default_name=path.stem)


def read_toml_file(path: str | Path) -> dict:
    """The TOML data of a user file (scenario, sweep or tuning spec); every problem is a
    one-line :class:`ScenarioError` (``FILE: file|toml: what is wrong``)."""
    src = str(path)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(src, "file", "no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the name
        raise ScenarioError(src, "file", f"cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, "toml", f"not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses into nested arrays/inline tables
        raise ScenarioError(src, "toml", "arrays or tables nested too deeply") from None
    return data


def scenario_from_dict(
    data: Mapping[str, Any], *, source: str = "<dict>", default_name: str = "scenario"
) -> Scenario:
    """Validate a parsed scenario table (the TOML layout) into a :class:`Scenario`."""

    def fail(fld: str, msg: str):
        raise ScenarioError(source, fld, msg)

    if not isinstance(data, Mapping):
        fail("file", "top level must be a table")
    _unknown(data, _TOP_KEYS, "", fail)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        fail("name", f"must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        fail("description", "must be a string")
    constants = _constants(data.get("constants", {}), fail)
    horizon = _number(data.get("horizon", 20.0), "horizon", constants, fail)
    if not horizon > 0:
        fail("horizon", f"must be > 0 s, got {horizon}")
    step = _number(data.get("output_step", 0.01), "output_step", constants, fail)
    if not 0 < step <= horizon:
        fail("output_step", f"must be in (0, horizon = {horizon}], got {step}")
    subs = data.get("subsystems")
    if subs is None:
        fail("subsystems", "missing: add at least one [[subsystems]] table")
    if not isinstance(subs, list) or not subs or not all(isinstance(s, Mapping) for s in subs):
        fail("subsystems", "must be a non-empty array of tables ([[subsystems]])")
    if "plant" in data:
        fmu, specs = _fmu_plant(data, subs, constants, source, fail)
    else:
        fmu, specs = None, _expression_plant(subs, constants, fail)
    solver = _solver(data.get("solver", {}), constants, fail)
    return Scenario(
        options=_table_options(data, subs, fail),
        name=name.strip(),
        solver=solver,
        subsystems=specs,
        horizon=horizon,
        output_step=step,
        constants=tuple(constants.items()),
        description=description,
        source=source,
        plant_fmu=fmu,
    )


def _expression_plant(subs, constants, fail) -> tuple[SubsystemSpec, ...]:
    """The subsystems of a plant given as ``x0`` and ``psi`` expressions."""
    orders = []
    for i, s in enumerate(subs, 1):
        x0 = s.get("x0")
        if x0 is None:
            fail(f"subsystems[{i}].x0", "missing: the initial state, one number per state")
        if not isinstance(x0, list):
            fail(f"subsystems[{i}].x0", f"must be a list of numbers, got {x0!r}")
        if len(x0) < 2:
            fail(
                f"subsystems[{i}].x0",
                f"order n_{i} = len(x0) = {len(x0)}; the method needs n_i >= 2 (docs/method.md §1)",
            )
        orders.append(len(x0))
    orders_t = tuple(orders)
    return tuple(_subsystem(i, s, orders_t, constants, fail) for i, s in enumerate(subs, 1))


def _fmu_plant(data, subs, constants, source, fail):
    """``[plant]`` (a plant FMU, :mod:`resilient_dsc.fmuplant.spec`) and its subsystems:
    ``order``, ``input``, ``output``, ``sensitivity`` and the controller, no ``x0``/``psi``.

    Each subsystem's model carries ``x0 = (1, ..., 1)``: the scale of the ``[plant.start]``
    values (what the ``x0_scale`` axes multiply; the FMU owns the initial state)."""
    known = (_SUB_KEYS - {"x0", "psi"}) | SUBSYSTEM_KEYS
    specs = []
    for i, s in enumerate(subs, 1):
        pre = f"subsystems[{i}]."
        for key in ("x0", "psi"):
            if key in s:
                fail(pre + key, f"the plant is the FMU of [plant]: remove {key} (give order)")
        _unknown(s, known, pre, fail)
        n = s.get("order")
        if n is None:
            fail(pre + "order", "missing: n_i, the controller's observer dimension (>= 2)")
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            fail(pre + "order", f"must be an integer >= 2 (docs/method.md §1), got {n!r}")
        for key in ("input", "output"):
            if key in s and not (isinstance(s[key], str) and s[key]):
                fail(pre + key, f"must be the name of an FMU variable, got {s[key]!r}")
        if "sensitivity" not in s:
            fail(
                pre + "sensitivity",
                "missing: phi_i(t) as an expression in t, e.g. '1 + 0.3*sin(t)'",
            )
        phi, phi_text = _expression(
            s["sensitivity"], pre + "sensitivity", frozenset({"t"}), constants, _phi_hint, fail
        )
        _phi_at_start(phi, pre + "sensitivity", fail)
        model = SubsystemModel(x0=(1.0,) * n, psi=(), sensitivity=phi)
        gains = _controller(s.get("controller"), pre + "controller", n, constants, fail)
        specs.append(SubsystemSpec(model, gains, (), phi_text))
    spec = parse_plant(
        data["plant"],
        subs,
        source=source,
        number=lambda value, fld: _number(value, fld, constants, fail),
        fail=fail,
        sampled="sample_period" in data,
    )
    return spec, tuple(specs)


def _solver(table, constants, fail) -> tuple[tuple[str, Any], ...]:
    """Optional ``[solver]`` table: per-scenario integrator defaults."""
    if not isinstance(table, Mapping):
        fail("solver", "must be a table")
    _unknown(table, _SOLVER_KEYS, "solver.", fail)
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == "method":
            bad = unknown_method(value)  # any method of the registry
            if bad:
                fail("solver.method", bad)
            out[key] = value
        else:
            v = _number(value, f"solver.{key}", constants, fail)
            if not v > 0:
                fail(f"solver.{key}", f"must be > 0, got {v}")
            out[key] = v
    return tuple(sorted(out.items()))


def _unknown(table: Mapping, known: set[str], prefix: str, fail) -> None:
    for key in table:
        if key not in known:
            fail(f"{prefix}{key}", f"unknown field (known: {', '.join(sorted(known))})")


def _constants(table, fail) -> dict[str, float]:
    if not isinstance(table, Mapping):
        fail("constants", "must be a table of name = number")
    out: dict[str, float] = {}
    for key, value in table.items():
        fld = f"constants.{key}"
        if not _IDENT.match(key):
            fail(fld, "a constant's name must be an identifier")
        if _RESERVED.match(key) or key in FUNCTIONS:
            fail(fld, f"{key!r} is reserved (t, x{{i}}_{{j}}, u{{i}} and function names)")
        out[key] = _number(value, fld, out, fail)
    return out


def _number(value, fld: str, constants: Mapping[str, float], fail) -> float:
    """A number, or a string expression of numbers and earlier constants."""
    if isinstance(value, bool):
        fail(fld, f"expected a number, got {value!r}")
    if isinstance(value, int | float):
        try:
            v = float(value)
        except OverflowError:  # an integer beyond the float range (TOML allows any length)
            fail(fld, f"must be finite, got an integer of {len(str(abs(value)))} digits")
    elif isinstance(value, str):
        try:
            from ..expr import evaluate

            v = evaluate(parse(value, frozenset(), constants), {})
        except ExpressionError as exc:
            fail(fld, str(exc))
        except (ValueError, ZeroDivisionError, OverflowError) as exc:
            fail(fld, f"cannot evaluate {value!r}: {exc}")
    else:
        fail(fld, f"expected a number, got {type(value).__name__} {value!r}")
    if not math.isfinite(v):
        fail(fld, f"must be finite, got {v}")
    return v


def _numbers(value, fld: str, constants, fail) -> tuple[float, ...]:
    if not isinstance(value, list):
        fail(fld, f"expected a list of numbers, got {value!r}")
    return tuple(_number(v, f"{fld}[{j}]", constants, fail) for j, v in enumerate(value, 1))


def _expression(text, fld: str, variables, constants, hint, fail) -> tuple[Expr, str]:
    if isinstance(text, bool):
        fail(fld, f"expected an expression string, got {text!r}")
    if isinstance(text, int | float):
        text = repr(_number(text, fld, constants, fail))
    if not isinstance(text, str):
        fail(fld, f"expected an expression string, got {type(text).__name__}")
    try:
        return parse(text, variables, constants, hint=hint), text
    except ExpressionError as exc:
        fail(fld, str(exc))


def _subsystem(i: int, s: Mapping, orders, constants, fail) -> SubsystemSpec:
    pre = f"subsystems[{i}]."
    _unknown(s, _SUB_KEYS, pre, fail)
    n = orders[i - 1]
    x0 = _numbers(s["x0"], pre + "x0", constants, fail)
    if "sensitivity" not in s:
        fail(pre + "sensitivity", "missing: phi_i(t) as an expression in t, e.g. '1 + 0.3*sin(t)'")
    phi, phi_text = _expression(
        s["sensitivity"], pre + "sensitivity", frozenset({"t"}), constants, _phi_hint, fail
    )
    _phi_at_start(phi, pre + "sensitivity", fail)
    psi_raw = s.get("psi")
    if psi_raw is None:
        fail(pre + "psi", f"missing: a list of {n} expressions psi_{{{i},1..{n}}}")
    if not isinstance(psi_raw, list):
        fail(pre + "psi", "must be a list of expression strings")
    if len(psi_raw) != n:
        fail(pre + "psi", f"has {len(psi_raw)} entries but len(x0) = {n}: give one per state")
    variables = psi_variables(i, orders)
    hint = psi_hint(i, orders)
    psi, psi_text = [], []
    for j, text in enumerate(psi_raw, 1):
        e, t = _expression(text, f"{pre}psi[{j}]", variables, constants, hint, fail)
        psi.append(e)
        psi_text.append(t)
    model = SubsystemModel(x0=x0, psi=tuple(psi), sensitivity=phi)
    gains = _controller(s.get("controller"), pre + "controller", n, constants, fail)
    return SubsystemSpec(model, gains, tuple(psi_text), phi_text)


def _phi_at_start(phi: Expr, fld: str, fail) -> None:
    """phi_i(0) must be a finite number: the observer starts from y_i(0) = phi_i(0) x_i,1(0)
    (a math error later in the run ends it as ``nonfinite``, naming the signal)."""
    from ..expr import evaluate

    try:
        v = evaluate(phi, {"t": 0.0})
    except (ArithmeticError, ValueError) as exc:
        fail(fld, f"phi_i(0) cannot be evaluated: {exc}")
    if not math.isfinite(v):
        fail(fld, f"phi_i(0) must be a finite number, got {v}")


def _phi_hint(name: str) -> str:
    return f"unknown name {name!r}: the sensitivity phi_i(t) may use only t and constants"


def _controller(table, pre: str, n: int, constants, fail) -> Gains:
    if table is None:
        fail(pre, "missing: add a [subsystems.controller] table with a type")
    if not isinstance(table, Mapping):
        fail(pre, "must be a table")
    kind = table.get("type")
    if kind not in CONTROLLER_TYPES:
        fail(pre + ".type", f"must be one of {', '.join(CONTROLLER_TYPES)}, got {kind!r}")
    _unknown(table, _CONTROLLER_KEYS[kind], pre + ".", fail)
    for key in _REQUIRED[kind]:
        if key not in table:
            fail(
                f"{pre}.{key}", f"missing (a {kind} controller needs {', '.join(_REQUIRED[kind])})"
            )

    def num(key):
        return _number(table[key], f"{pre}.{key}", constants, fail)

    lengths = {"b": n, "alpha": n, "k": n, "a": n, "c": n, "xhat0": n, "kappa": n - 1}

    def nums(key):
        values = _numbers(table[key], f"{pre}.{key}", constants, fail)
        if len(values) != lengths[key]:
            fail(
                f"{pre}.{key}",
                f"expected {lengths[key]} values for n = {n} (len(x0)), got {len(values)}",
            )
        return values

    try:
        if kind == "domination":
            return DominationGains(
                n=n,
                L=num("L") if "L" in table else None,
                a=nums("a") if "a" in table else None,
                c=nums("c") if "c" in table else None,
                xhat0=nums("xhat0") if "xhat0" in table else None,
            )
        kappa = table["kappa"]
        kappa = nums("kappa") if isinstance(kappa, list) else num("kappa")
        return ProposedGains(
            D=num("D"),
            b=nums("b"),
            alpha=nums("alpha"),
            kappa=kappa,
            delta=num("delta"),
            rho=num("rho") if "rho" in table else 0.0,
            sigma=num("sigma"),
            k=nums("k"),
            xhat0=nums("xhat0") if "xhat0" in table else None,
            Pihat0=num("Pihat0") if "Pihat0" in table else 0.0,
            adaptive=kind == "proposed",
        )
    except GainError as exc:
        fail(f"{pre}.{exc.field}", exc.message)
