"""Real-loop settings of a scenario: sample period, sensors, actuators, faults.

TOML layout (every table optional)::

    sample_period = 0.005            # s; absent = continuous-time controllers
    [sensor]                         # defaults for every subsystem
    quantum = 1e-3
    noise = { std = 0.01, seed = 1, kind = "white" }   # or kind = "colored", tau = 0.05
    [actuator]
    u_max = 50.0

    [[subsystems]]
    ...
    [subsystems.sensor]              # replaces the top-level keys it names, for this subsystem
    [subsystems.actuator]
    [subsystems.fault]
    type = "step"                    # or "ramp", "dropout" (see realloop.faults)
    time = 5.0
    value = 0.4

A top-level noise table with ``seed = s`` gives subsystem ``i`` the seed ``s + i - 1`` (so the
sensors' noises are independent); a subsystem's own noise table keeps its seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from ..scenarios.schema import register_table_reader
from .devices import ActuatorModel, NoiseModel, SensorModel
from .faults import FAULTS, Fault

SENSOR_KEYS = {"noise", "quantum"}
NOISE_KEYS = {"std", "seed", "kind", "tau"}
ACTUATOR_KEYS = {"u_max"}
FAULT_KEYS = {
    "step": {"type", "time", "value", "width"},
    "ramp": {"type", "time", "rate", "floor"},
    "dropout": {"type", "time", "period", "duration", "floor", "width"},
}
FAULT_REQUIRED = {
    "step": ("time", "value"),
    "ramp": ("time", "rate"),
    "dropout": ("time", "period", "duration"),
}

Fail = Callable[[str, str], Any]  #: fail(field, message) raises


@dataclass(frozen=True)
class RealLoopSpec:
    """Per-subsystem devices and the common sample period (None: continuous time)."""

    sample_period: float | None
    sensors: tuple[SensorModel, ...]
    actuators: tuple[ActuatorModel, ...]
    faults: tuple[Fault | None, ...]

    def __post_init__(self) -> None:
        Ts = self.sample_period
        if Ts is not None and not (math.isfinite(Ts) and Ts > 0):
            raise ValueError(f"sample_period: must be > 0 s, got {Ts}")
        if not len(self.sensors) == len(self.actuators) == len(self.faults):
            raise ValueError("sensors, actuators and faults need one entry per subsystem")

    @classmethod
    def ideal(cls, N: int) -> RealLoopSpec:
        """Continuous time, exact sensors, no saturation, no fault."""
        return cls(None, (SensorModel(),) * N, (ActuatorModel(),) * N, (None,) * N)

    @property
    def N(self) -> int:
        return len(self.sensors)

    @property
    def active(self) -> bool:
        """Anything beyond the ideal continuous loop?"""
        return (
            self.sample_period is not None
            or not all(s.ideal for s in self.sensors)
            or not all(a.ideal for a in self.actuators)
            or any(f is not None for f in self.faults)
        )

    def with_overrides(
        self,
        *,
        sample_period: float | None = None,
        u_max: float | None = None,
        quantum: float | None = None,
        noise: Mapping[str, Any] | NoiseModel | None = None,
    ) -> RealLoopSpec:
        """Global overrides (``simulate`` keywords, CLI flags) applied to every subsystem.

        ``noise`` as a table gets the per-subsystem seed rule of the module docstring.
        """
        spec = self
        if sample_period is not None:
            spec = replace(spec, sample_period=float(sample_period))
        if u_max is not None:
            spec = replace(
                spec, actuators=tuple(ActuatorModel(float(u_max)) for _ in range(self.N))
            )
        sensors = list(spec.sensors)
        if quantum is not None:
            sensors = [replace(s, quantum=float(quantum)) for s in sensors]
        if noise is not None:
            if isinstance(noise, NoiseModel):
                models = [replace(noise, seed=noise.seed + i) for i in range(self.N)]
            else:
                models = [parse_noise(noise, "noise", _raise, seed_offset=i) for i in range(self.N)]
            sensors = [replace(s, noise=m) for s, m in zip(sensors, models, strict=True)]
        return replace(spec, sensors=tuple(sensors))

    def describe(self) -> str:
        """One line for logs: the non-ideal parts."""
        parts = []
        if self.sample_period is not None:
            parts.append(f"Ts = {self.sample_period * 1e3:g} ms (ZOH)")
        for i in range(self.N):
            a, s, f = self.actuators[i], self.sensors[i], self.faults[i]
            if not a.ideal:
                parts.append(f"u_max{i + 1} = {a.u_max:g}")
            if s.quantum is not None:
                parts.append(f"quantum{i + 1} = {s.quantum:g}")
            if s.noise is not None and s.noise.std > 0:
                parts.append(f"noise{i + 1} = {s.noise.kind} std {s.noise.std:g}")
            if f is not None:
                parts.append(f"fault{i + 1} = {f.kind}")
        return ", ".join(parts) if parts else "ideal continuous loop"


def _raise(field: str, message: str):
    raise ValueError(f"{field}: {message}")


# ----------------------------------------------------------------------------- parsing
def _num(value, fld: str, fail: Fail, *, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(fld, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range
        fail(fld, f"the number {str(value)[:12]}... ({len(str(value))} digits) is too large")
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        fail(fld, f"must be finite, got {v}")
    return v


def _table(value, fld: str, fail: Fail) -> Mapping:
    if not isinstance(value, Mapping):
        fail(fld, f"must be a table, got {value!r}")
    return value


def _unknown(table: Mapping, known: set[str], fld: str, fail: Fail) -> None:
    for key in table:
        if key not in known:
            fail(f"{fld}.{key}", f"unknown field (known: {', '.join(sorted(known))})")


def parse_sample_period(value, fail: Fail, fld: str = "sample_period") -> float:
    """``sample_period`` > 0 s."""
    v = _num(value, fld, fail)
    if not v > 0:
        fail(fld, f"must be > 0 s (omit it for continuous time), got {v}")
    return v


def parse_noise(table, fld: str, fail: Fail, *, seed_offset: int = 0) -> NoiseModel:
    """``noise = {std, seed, kind, tau}``."""
    table = _table(table, fld, fail)
    _unknown(table, NOISE_KEYS, fld, fail)
    if "std" not in table:
        fail(f"{fld}.std", "missing: the standard deviation of the noise (units of y)")
    std = _num(table["std"], f"{fld}.std", fail)
    if std < 0:
        fail(f"{fld}.std", f"must be >= 0, got {std}")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail(f"{fld}.seed", f"must be an integer >= 0, got {seed!r}")
    kind = table.get("kind", "white")
    if kind not in ("white", "colored"):
        fail(f"{fld}.kind", f'must be "white" or "colored", got {kind!r}')
    tau = table.get("tau")
    if kind == "colored":
        if tau is None:
            fail(f"{fld}.tau", "missing: colored noise needs its time constant tau (s)")
        tau = _num(tau, f"{fld}.tau", fail)
        if not tau > 0:
            fail(f"{fld}.tau", f"must be > 0 s, got {tau}")
    elif tau is not None:
        fail(f"{fld}.tau", 'only colored noise has a time constant: set kind = "colored"')
    return NoiseModel(std=std, seed=seed + seed_offset, kind=kind, tau=tau)


def parse_sensor(table, fld: str, fail: Fail, base: SensorModel, seed_offset: int) -> SensorModel:
    """``[sensor]`` / ``[subsystems.sensor]``: keys it names replace those of ``base``."""
    table = _table(table, fld, fail)
    _unknown(table, SENSOR_KEYS, fld, fail)
    out = base
    if "quantum" in table:
        q = _num(table["quantum"], f"{fld}.quantum", fail)
        if not q > 0:
            fail(f"{fld}.quantum", f"must be > 0 (the quantisation step of y), got {q}")
        out = replace(out, quantum=q)
    if "noise" in table:
        out = replace(
            out, noise=parse_noise(table["noise"], f"{fld}.noise", fail, seed_offset=seed_offset)
        )
    return out


def parse_actuator(table, fld: str, fail: Fail, base: ActuatorModel) -> ActuatorModel:
    """``[actuator]`` / ``[subsystems.actuator]``: ``u_max`` > 0 (``inf``: no limit)."""
    table = _table(table, fld, fail)
    _unknown(table, ACTUATOR_KEYS, fld, fail)
    if "u_max" not in table:
        return base
    v = _num(table["u_max"], f"{fld}.u_max", fail, allow_inf=True)
    if not v > 0:
        fail(f"{fld}.u_max", f"must be > 0 (inf for no limit), got {v}")
    return ActuatorModel(v)


def parse_fault(table, fld: str, fail: Fail) -> Fault:
    """``[subsystems.fault]`` with ``type = "step" | "ramp" | "dropout"``."""
    table = _table(table, fld, fail)
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in FAULTS:  # a list/table is not hashable
        fail(f"{fld}.type", f"must be one of {', '.join(FAULTS)}, got {kind!r}")
    _unknown(table, FAULT_KEYS[kind], fld, fail)
    for key in FAULT_REQUIRED[kind]:
        if key not in table:
            fail(
                f"{fld}.{key}", f"missing (a {kind} fault needs {', '.join(FAULT_REQUIRED[kind])})"
            )
    values = {k: _num(v, f"{fld}.{k}", fail) for k, v in table.items() if k != "type"}
    try:
        return FAULTS[kind](**values)
    except ValueError as exc:
        key, _, msg = str(exc).partition(": ")
        fail(f"{fld}.{key}", msg)


def parse_realloop(data: Mapping, subsystems: list[Mapping], fail: Fail) -> RealLoopSpec:
    """Read ``sample_period``, ``[sensor]``, ``[actuator]`` and every subsystem's
    ``sensor``/``actuator``/``fault`` tables (fields 1-based, e.g. ``subsystems[2].fault.time``)."""
    Ts = parse_sample_period(data["sample_period"], fail) if "sample_period" in data else None
    sensors, actuators, faults = [], [], []
    for i, s in enumerate(subsystems, 1):
        pre = f"subsystems[{i}]."
        sensor = SensorModel()
        if "sensor" in data:
            sensor = parse_sensor(data["sensor"], "sensor", fail, sensor, seed_offset=i - 1)
        if "sensor" in s:
            sensor = parse_sensor(s["sensor"], pre + "sensor", fail, sensor, seed_offset=0)
        actuator = ActuatorModel()
        if "actuator" in data:
            actuator = parse_actuator(data["actuator"], "actuator", fail, actuator)
        if "actuator" in s:
            actuator = parse_actuator(s["actuator"], pre + "actuator", fail, actuator)
        fault = parse_fault(s["fault"], pre + "fault", fail) if "fault" in s else None
        sensors.append(sensor)
        actuators.append(actuator)
        faults.append(fault)
    return RealLoopSpec(Ts, tuple(sensors), tuple(actuators), tuple(faults))


#: the scenario schema reads the real loop's tables through this reader (validated at load)
register_table_reader("realloop", {"sample_period", "sensor", "actuator", "fault"}, parse_realloop)


def realloop_spec(scenario) -> RealLoopSpec:
    """The scenario's :class:`RealLoopSpec` (stored in ``Scenario.options["realloop"]``)."""
    spec = dict(scenario.options).get("realloop")
    return spec if spec is not None else RealLoopSpec.ideal(scenario.N)
