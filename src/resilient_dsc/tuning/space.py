"""The search space: Optuna distributions of the free gains and gains from a trial's values.

A free gain shared by all subsystems is one parameter named as in the spec (``alpha[1]``);
with ``per_subsystem = true`` it is one parameter per subsystem, ``alpha[1]@2`` for
subsystem 2. A vector gain without ``[j]`` (``kappa``) sets every entry to the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..control import GainError, Gains, ProposedGains
from ..errors import InputError
from ..scenarios.schema import Scenario
from ..sim.simulate import resolve_gains
from ..sweeps.run import apply_gain
from .spec import FreeGain, TuneSpec


def base_gains(spec: TuneSpec, scenario: Scenario) -> list[Gains]:
    """The scenario's own gains for ``spec.controller`` (domination: L by the gain rule)."""
    try:
        return resolve_gains(scenario, spec.controller)
    except InputError as exc:
        raise InputError(f"{spec.source}: controller: {exc}") from None


def param_names(spec: TuneSpec, N: int) -> list[tuple[str, FreeGain, int | None]]:
    """``(parameter name, free gain, subsystem or None)`` in a fixed order."""
    out = []
    for g in spec.free:
        if spec.per_subsystem:
            out.extend((f"{g.name}@{i}", g, i) for i in range(1, N + 1))
        else:
            out.append((g.name, g, None))
    return out


def distributions(spec: TuneSpec, N: int) -> dict:
    """Optuna ``FloatDistribution`` of every parameter, in :func:`param_names` order."""
    from optuna.distributions import FloatDistribution

    return {
        name: FloatDistribution(g.low, g.high, log=g.log) for name, g, _ in param_names(spec, N)
    }


def gains_of(spec: TuneSpec, base: list[Gains], params: Mapping[str, float]) -> list[Gains]:
    """Per-subsystem gains with the trial's ``params`` applied to ``base`` (raises GainError)."""
    out = []
    for i, g in enumerate(base, 1):
        for name, free, sub in param_names(spec, len(base)):
            if sub is not None and sub != i:
                continue
            g = apply_gain(g, free.field, {free.index: float(params[name])}, i)
        out.append(g)
    return out


def own_params(spec: TuneSpec, base: list[Gains]) -> dict[str, float] | None:
    """The scenario's own gains as parameters (None if one lies outside its bounds)."""
    out = {}
    for name, free, sub in param_names(spec, len(base)):
        subs = [sub] if sub is not None else range(1, len(base) + 1)
        vals = []
        for i in subs:
            v = getattr(base[i - 1], free.field, None)
            if v is None:
                return None
            if isinstance(v, tuple):
                v = v[free.index - 1] if free.index is not None else v
                vals.extend(v if isinstance(v, tuple) else [v])
            else:
                vals.append(v)
        v = float(vals[0])
        if any(not math.isclose(x, v) for x in vals) or not free.low <= v <= free.high:
            return None
        out[name] = v
    return out


def check_space(spec: TuneSpec, base: list[Gains]) -> None:
    """Refuse bounds the controller cannot take (entry out of range, D < 1, ...) up front."""
    names = param_names(spec, len(base))
    for free in spec.free:
        if free.index is not None:
            for i, g in enumerate(base, 1):
                n = len(getattr(g, free.field))
                if free.index > n:
                    raise InputError(
                        f"{spec.source}: free.{free.name}: subsystem {i} has only {n} entries "
                        f"of {free.field}"
                    )
    for corner in ("low", "high"):
        params = {name: getattr(free, corner) for name, free, _ in names}
        try:
            gains_of(spec, base, params)
        except GainError as exc:
            bad = next((n for n, f, _ in names if f.field == exc.field.split("[")[0]), "free")
            raise InputError(
                f"{spec.source}: free.{bad.split('@')[0]}.{corner}: {exc.message}"
            ) from None
    if spec.controller != "domination" and not all(isinstance(g, ProposedGains) for g in base):
        raise InputError(f"{spec.source}: controller: every subsystem needs proposed gains")


def gain_table(gains: list[Gains]) -> list[dict]:
    """JSON-ready gains per subsystem (every numeric field)."""
    out = []
    for g in gains:
        row = {}
        for key in ("D", "b", "alpha", "kappa", "delta", "rho", "sigma", "k", "L"):
            if hasattr(g, key):
                v = getattr(g, key)
                row[key] = list(v) if isinstance(v, tuple) else v
        out.append(row)
    return out
