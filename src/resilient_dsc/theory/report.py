"""``check(scenario) -> DesignReport``: what Theorem 1 guarantees for a scenario's gains.

Per subsystem: observer matrices and poles (docs/method.md §2), ``omega_{i,1}`` (12),
``omega_{i,2}`` (14), every docs/method.md §4 condition with value / requirement / margin, the
A2 estimate of each ``k_{i,m}`` (:mod:`.a2`) and the A3 extremes of ``phi_i`` (:mod:`.a3`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..control.gains import ProposedGains
from ..errors import InputError
from ..scenarios import Scenario, load_scenario
from .a2 import DEN_FLOOR, A2Estimate, Box, estimate_k
from .a3 import A3Bounds, sensitivity_bounds
from .observer import B_s, P_s, lyapunov_residual, observer_poles, spectral_norm
from .theorem import (
    Condition,
    D_min_theorem,
    case2_z_bound,
    omega1,
    omega2,
    theorem_conditions,
)


@dataclass(frozen=True)
class SubsystemReport:
    """Design facts of subsystem ``index`` (1-based)."""

    index: int
    order: int
    controller: str
    a2: tuple[A2Estimate, ...]
    a3: A3Bounds
    # theory (None for a domination controller: Theorem 1 is about the proposed law)
    hurwitz: bool | None = None
    observer_poles: tuple[complex, ...] | None = None
    P_s_norm: float | None = None
    B_s_norm: float | None = None
    lyapunov_residual: float | None = None
    omega1: float | None = None
    omega2: float | None = None
    D: float | None = None
    D_min_theorem: float | None = None
    case2_z_bound: float | None = None
    conditions: tuple[Condition, ...] = ()

    @property
    def k_given(self) -> list[float] | None:
        ks = [e.k_given for e in self.a2]
        return None if any(k is None for k in ks) else ks

    @property
    def k_estimated(self) -> list[float]:
        return [e.k_estimated for e in self.a2]

    @property
    def a2_holds(self) -> bool | None:
        hs = [e.holds for e in self.a2]
        return None if any(h is None for h in hs) else all(hs)

    @property
    def a2_counterexample(self) -> dict | None:
        for e in self.a2:
            if e.counterexample is not None:
                return {"m": e.m, **e.counterexample}
        return None

    @property
    def conditions_hold(self) -> bool | None:
        """All evaluable conditions hold (None if there are none)."""
        ev = [c.holds for c in self.conditions if c.holds is not None]
        return all(ev) if ev else None

    def to_dict(self) -> dict[str, Any]:
        poles = None
        if self.observer_poles is not None:
            poles = [[float(z.real), float(z.imag)] for z in self.observer_poles]
        return _clean(
            {
                "index": self.index,
                "order": self.order,
                "controller": self.controller,
                "hurwitz": self.hurwitz,
                "observer_poles": poles,
                "P_s_norm": self.P_s_norm,
                "B_s_norm": self.B_s_norm,
                "lyapunov_residual": self.lyapunov_residual,
                "omega1": self.omega1,
                "omega2": self.omega2,
                "D": self.D,
                "D_min_theorem": self.D_min_theorem,
                "D_min_theorem_definition": "4*omega1: infimum of D = 4(omega1 + D*), D* > 0",
                "case2_z_bound": self.case2_z_bound,
                "conditions": [c.to_dict() for c in self.conditions],
                "k_given": self.k_given,
                "k_estimated": self.k_estimated,
                "a2_holds": self.a2_holds,
                "a2_counterexample": self.a2_counterexample,
                "a2": [e.to_dict() for e in self.a2],
                **self.a3.to_dict(),
            }
        )


@dataclass(frozen=True)
class DesignReport:
    """Result of :func:`check`: one :class:`SubsystemReport` per subsystem plus the settings."""

    scenario: str
    source: str
    N: int
    subsystems: tuple[SubsystemReport, ...]
    box: dict[str, tuple[float, float]]
    box_origin: str  #: how the input part of the box was chosen
    samples: int
    seed: int
    notes: tuple[str, ...] = field(default=())

    @property
    def all_hold(self) -> bool:
        """Every evaluable condition, A2 and A3 hold on every subsystem."""
        return all(
            s.conditions_hold is not False and s.a2_holds is not False and s.a3.holds
            for s in self.subsystems
        )

    def to_dict(self) -> dict[str, Any]:
        return _clean(
            {
                "scenario": self.scenario,
                "source": self.source,
                "N": self.N,
                "subsystems": [s.to_dict() for s in self.subsystems],
                "a2_box": {k: list(v) for k, v in self.box.items()},
                "a2_box_origin": self.box_origin,
                "a2_samples": self.samples,
                "a2_seed": self.seed,
                "a2_denominator_floor": DEN_FLOOR,
                "a2_estimate_is": "sampled lower bound on the smallest k over the box",
                "all_hold": self.all_hold,
                "notes": list(self.notes),
            }
        )


def _clean(obj):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to the strings inf/nan."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        if math.isfinite(v):
            return v
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


# ----------------------------------------------------------------------------- box
def default_box(scenario: Scenario, u_max: Sequence[float]) -> dict[str, tuple[float, float]]:
    """The A2 box of the design check.

    ``t`` in ``[0, T]``; ``x_{i,j}`` in ``+-max(1, 2 |x_{i,j}(0)|)``; ``u_i`` in ``+-u_max[i-1]``.
    """
    box: dict[str, tuple[float, float]] = {"t": (0.0, float(scenario.horizon))}
    for i, s in enumerate(scenario.subsystems, 1):
        for j, x0 in enumerate(s.model.x0, 1):
            r = max(1.0, 2.0 * abs(float(x0)))
            box[f"x{i}_{j}"] = (-r, r)
        box[f"u{i}"] = (-float(u_max[i - 1]), float(u_max[i - 1]))
    return box


def simulated_u_max(scenario: Scenario) -> tuple[list[float], str]:
    """max |u_i| of one reference simulation of the scenario as given, and a description."""
    from ..front import simulate

    result = simulate(scenario, backend="reference")
    out = []
    for i in range(1, scenario.N + 1):
        u = np.asarray(result[f"u{i}"], dtype=float)
        u = u[np.isfinite(u)]
        out.append(float(np.max(np.abs(u))) if u.size else 1.0)
    how = f"u_i within max |u_i| of a reference simulation of the scenario, status {result.status}"
    if not result.ok:
        how += f"; the run did not finish: {result.message}"
    return out, how


def _check_box(box: Mapping[str, tuple[float, float]], source: str) -> dict:
    out = {}
    for name, pair in box.items():
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InputError(f"{source}: box.{name}: expected (lo, hi), got {pair!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InputError(f"{source}: box.{name}: need finite lo <= hi, got ({lo}, {hi})")
        out[name] = (lo, hi)
    return out


# ----------------------------------------------------------------------------- check
def check(
    scenario: Scenario | str | Path,
    *,
    samples: int = 4096,
    seed: int = 0,
    u_max: float | Sequence[float] | None = None,
    box: Box | None = None,
    starts: int = 8,
    progress: Callable[[str], None] | None = None,
) -> DesignReport:
    """Evaluate what Theorem 1, A2 and A3 say about ``scenario``.

    Parameters
    ----------
    scenario : Scenario, shipped name or ``.toml`` path
    samples : Sobol points per ``psi_{i,m}`` for the A2 estimate (rounded up to a power of 2)
    seed : seed of the scrambled Sobol sequence
    u_max : bound(s) of ``|u_i|`` for the A2 box; None: max |u_i| of one reference simulation
        of the scenario (:func:`resilient_dsc.simulate`; ~20 s for example1)
    box : ``name -> (lo, hi)`` overriding entries of the default box (``t``, ``x{i}_{j}``,
        ``u{i}``)
    starts : local maximisations per ``psi_{i,m}``
    progress : called with one line per step (e.g. ``print`` to stderr)
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    src = scenario.source
    if int(samples) < 1:
        raise InputError(f"{src}: samples: must be >= 1, got {samples}")
    say = progress or (lambda _msg: None)
    N = scenario.N
    if u_max is None and box is not None and all(f"u{i}" in box for i in range(1, N + 1)):
        u_max = [max(abs(box[f"u{i}"][0]), abs(box[f"u{i}"][1])) for i in range(1, N + 1)]
    if u_max is None:
        say(
            "simulating the scenario once (reference path) for the |u_i| range of the A2 box "
            "(example1 takes ~20 s; --u-max skips this) ..."
        )
        umax, how = simulated_u_max(scenario)
    else:
        umax = [float(u_max)] * N if np.isscalar(u_max) else [float(v) for v in u_max]
        if len(umax) != N or not all(math.isfinite(v) and v >= 0 for v in umax):
            raise InputError(f"{src}: u_max: need {N} finite values >= 0, got {u_max!r}")
        how = "u_i within the given u_max"
    full_box = default_box(scenario, umax)
    if box is not None:
        extra = [k for k in box if k not in full_box]
        if extra:
            raise InputError(
                f"{src}: box: unknown variable(s) {', '.join(extra)} (known: {', '.join(full_box)})"
            )
        full_box.update(_check_box(box, src))
        how += "; entries overridden by the caller"
    faults = _faults(scenario)
    reports = []
    for i, spec in enumerate(scenario.subsystems, 1):
        npsi = len(spec.model.psi)  # 0 for a plant FMU
        say(f"subsystem {i}: A3 on [0, {scenario.horizon:g}] s, A2 for {npsi} psi ...")
        a3 = sensitivity_bounds(spec.model.sensitivity, i, scenario.horizon, source=src)
        a3 = _with_fault(a3, faults[i - 1], scenario.horizon)
        g = spec.controller
        k_given = g.k if isinstance(g, ProposedGains) else (None,) * spec.model.n
        a2 = tuple(
            estimate_k(
                e,
                i,
                m,
                scenario.orders,
                full_box,
                k_given=k_given[m - 1],
                samples=samples,
                seed=seed,
                starts=starts,
            )
            for m, e in enumerate(spec.model.psi, 1)
        )
        if isinstance(g, ProposedGains):
            reports.append(_theory(i, g, N, a2, a3))
        else:
            reports.append(SubsystemReport(i, spec.model.n, g.kind, a2, a3))
    notes = [
        "k_estimated is a sampled lower bound on the smallest A2 constant over the box, "
        "not a proof that A2 holds",
        "conditions are sufficient, not necessary: a FAIL means Theorem 1 does not cover "
        "these gains, not that the loop is unstable",
        "the kappa condition needs M_Phi and iota of the proof and is not evaluable",
    ]
    if scenario.plant_fmu is not None:  # a plant FMU has no psi expressions to sample
        notes.append(
            f"A2 is not evaluable: the plant is the FMU {scenario.plant_fmu.name} (no psi "
            "expressions); the observer, gain (Theorem 1) and A3 conditions are checked"
        )
    if any(not isinstance(s.controller, ProposedGains) for s in scenario.subsystems):
        notes.append(
            "Theorem 1 concerns the proposed controller: domination subsystems get "
            "only the A2 and A3 checks"
        )
    return DesignReport(
        scenario=scenario.name,
        source=src,
        N=N,
        subsystems=tuple(reports),
        box=full_box,
        box_origin=how,
        samples=2 ** max(0, math.ceil(math.log2(max(int(samples), 1)))),
        seed=int(seed),
        notes=tuple(notes),
    )


def _faults(scenario) -> list:
    """The sensor fault of each subsystem (``[subsystems.fault]``), None where absent."""
    from ..realloop.options import realloop_spec

    return list(realloop_spec(scenario).faults)


def _with_fault(a3: A3Bounds, fault, horizon: float) -> A3Bounds:
    """Add the A3 bounds of the faulted sensitivity ``h_i(t) phi_i(t)`` (product rule)."""
    if fault is None:
        return a3
    from ..realloop.faults import fault_bounds

    b = fault_bounds(fault, horizon, base=(a3.phi_min, a3.phi_max, a3.dphi_max))
    info = {
        "type": type(fault).__name__,
        "phi_lo": b.phi_lo,
        "phi_hi": b.phi_hi,
        "dphi_hi": b.dphi_hi,
        "a3_holds": bool(b.a3_holds),
    }
    return replace(a3, fault=info)


def _theory(i: int, g: ProposedGains, N: int, a2, a3) -> SubsystemReport:
    P = P_s(g.b)
    Pn, Bn = spectral_norm(P), spectral_norm(B_s(g.b))
    poles = observer_poles(g.b)
    w1 = omega1(g.k, Pn, N)
    conds = theorem_conditions(g.D, g.alpha, g.kappa, w1, float(np.max(poles.real)))
    return SubsystemReport(
        index=i,
        order=g.n,
        controller=g.kind,
        a2=a2,
        a3=a3,
        hurwitz=bool(np.max(poles.real) < 0),
        observer_poles=tuple(complex(z) for z in poles),
        P_s_norm=Pn,
        B_s_norm=Bn,
        lyapunov_residual=lyapunov_residual(g.b, P),
        omega1=w1,
        omega2=omega2(g.D, Pn, Bn),
        D=g.D,
        D_min_theorem=D_min_theorem(w1),
        case2_z_bound=case2_z_bound(g.delta),
        conditions=tuple(conds),
    )
