"""``--suggest``: gains that meet every *evaluable* sufficient condition of Theorem 1.

Starting from the scenario's own gains, each value is raised only as far as the theorem asks
(never lowered), with the chosen positive margin ``star`` (docs/method.md §4):

* ``k_{i,m}``: kept where the A2 estimate is within it, else ``(1 + k_margin) k_estimated``;
* ``D_i = max(D_i, 4 (omega_{i,1} + star))``, ``omega_{i,1}`` (12) from the new ``k``;
* ``alpha_{i,1} = max(alpha_{i,1}, D_i + 1 + star)``, ``alpha_{i,j} = max(., 3/2 + star)``,
  ``alpha_{i,n} = max(., 1/2 + star)``;
* ``1/kappa_{i,j} = max(1/kappa_{i,j}, 1/2 + star)`` (the evaluable part of the kappa condition).

``b``, ``delta``, ``rho``, ``sigma`` are kept. Domination subsystems are left unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..control.gains import ProposedGains
from ..errors import InputError
from ..scenarios import Scenario
from .observer import P_s, spectral_norm
from .report import DesignReport
from .theorem import omega1


@dataclass(frozen=True)
class Suggestion:
    """The suggested scenario and, per subsystem, what changed and the margins chosen."""

    scenario: Scenario
    star: float  #: the margin D*, alpha*, kappa* used
    k_margin: float  #: relative margin over k_estimated where A2 failed
    changes: tuple[tuple[int, str, object, object], ...]  #: (i, field, old, new)

    def describe(self) -> str:
        lines = [
            f"margins: D* = alpha* = kappa* = {self.star:g}; k = (1 + {self.k_margin:g}) "
            "k_estimated where A2 failed"
        ]
        for i, name, old, new in self.changes:
            lines.append(f"  subsystem {i}: {name}: {_fmt(old)} -> {_fmt(new)}")
        if not self.changes:
            lines.append("  no change needed")
        return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, tuple | list):
        return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"
    return f"{v:.6g}"


def suggest_gains(
    scenario: Scenario, report: DesignReport, *, star: float = 1.0, k_margin: float = 0.1
) -> Suggestion:
    """Gains meeting every evaluable condition of docs/method.md §4 (see module docstring).

    Raises
    ------
    InputError
        A ``psi_{i,m}`` has no finite A2 estimate (no ``k`` can make A2 hold on the box).
    """
    if not (star > 0 and math.isfinite(star)):
        raise InputError(f"{scenario.source}: margin: must be > 0, got {star}")
    if not (k_margin >= 0 and math.isfinite(k_margin)):
        raise InputError(f"{scenario.source}: k_margin: must be >= 0, got {k_margin}")
    gains, changes = [], []
    for spec, rep in zip(scenario.subsystems, report.subsystems, strict=True):
        g, i = spec.controller, rep.index
        if not isinstance(g, ProposedGains):
            gains.append(g)
            continue
        k = list(g.k)
        for e in rep.a2:
            if e.holds is False:
                if not math.isfinite(e.k_estimated):
                    raise InputError(
                        f"{scenario.source}: subsystems[{i}].psi[{e.m}]: psi_{i},{e.m} is not "
                        "finite somewhere on the A2 box, no k_i,m can bound it; fix psi or the box"
                    )
                k[e.m - 1] = (1.0 + k_margin) * e.k_estimated
        w1 = omega1(k, spectral_norm(P_s(g.b)), scenario.N)
        D = max(g.D, 4.0 * (w1 + star))
        n = g.n
        alpha = list(g.alpha)
        alpha[0] = max(alpha[0], D + 1.0 + star)
        for j in range(1, n - 1):
            alpha[j] = max(alpha[j], 1.5 + star)
        alpha[n - 1] = max(alpha[n - 1], 0.5 + star)
        kappa = [min(kp, 1.0 / (0.5 + star)) for kp in g.kappa]
        new = replace(g, k=tuple(k), D=D, alpha=tuple(alpha), kappa=tuple(kappa))
        for name in ("k", "D", "alpha", "kappa"):
            old_v, new_v = getattr(g, name), getattr(new, name)
            if old_v != new_v:
                changes.append((i, name, old_v, new_v))
        gains.append(new)
    suggested = scenario.with_gains(gains).replace(
        name=f"{scenario.name}-suggested",
        description=f"{scenario.name} with gains meeting Theorem 1's evaluable conditions "
        f"(resilient-dsc check --suggest, margin {star:g})",
    )
    return Suggestion(suggested, float(star), float(k_margin), tuple(changes))
