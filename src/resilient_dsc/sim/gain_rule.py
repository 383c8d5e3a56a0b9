"""The documented gain rule for the ``domination`` baseline (docs/method.md §6).

The paper does not print the gains of ref. [27]. Rule: **L is the smallest value on
:data:`L_GRID` for which the nominal loop (phi_i = 1, every subsystem under the domination
controller with that common L) reaches the horizon (state within 1e3, at most 3e5
right-hand-side calls at rtol 1e-7) and ends with max |x_{i,1}| <= 0.02 over the last 5 s for
every i.** It is the fairest reading of [27]: the design it would give for ideal sensors,
with no extra margin, then run against the corrupted outputs. The chosen L is stored in
``SimulationResult.info["domination_L"]`` and printed with every result. The rule stops with
:class:`GainRuleError` at the first L whose linear modes (:func:`fastest_linear_mode`) alone
would take an explicit integrator past the budget: every larger L is stiffer still.
"""

from __future__ import annotations

import numpy as np

from ..control.gains import DominationGains
from ..errors import SimulationError
from .result import SETTLING_THRESHOLD

#: candidate values of L, in increasing order
L_GRID: tuple[float, ...] = (
    1.0,
    1.5,
    2.0,
    2.5,
    3.0,
    3.5,
    4.0,
    5.0,
    6.0,
    7.0,
    8.0,
    10.0,
    12.0,
    15.0,
    20.0,
    25.0,
    30.0,
)
RULE_RTOL = 1e-7  #: tolerances of the rule's nominal runs (looser than the default)
RULE_ATOL = 1e-9
RULE_BOUND = 1e3  #: a nominal run whose state passes this is not a stabilising design
RULE_MAX_NFEV = 300_000  #: nor is one that needs more right-hand-side calls than this
#: right-hand-side calls per unit of (time x |eigenvalue|) an explicit pair needs at least for
#: stability (RK23: 3 calls per step over a stability interval of ~2.5; RK45 1.8, DOP853 2)
EXPLICIT_CALLS_PER_STIFFNESS = 1.2


class GainRuleError(SimulationError):
    """No L on the grid stabilises the nominal loop (CLI: one line, exit 3)."""


def nominal_is_stable(result) -> bool:
    """The rule's test: finished, and max |x_{i,1}| over the last 5 s <= 0.02 for all i."""
    return result.ok and all(s["ultimate_bound"] <= SETTLING_THRESHOLD for s in result.summary())


def smallest_stabilising_L(scenario, simulate, grid: tuple[float, ...] = L_GRID) -> float:
    """Smallest L on ``grid`` that stabilises the nominal (phi = 1) domination loop, each
    candidate run by ``simulate`` (the continuous loop's ``simulate_loop``, passed in: this
    module sits below it; the public entry is :func:`.simulate.choose_domination_L`)."""
    nominal = scenario.nominal()
    tried = []
    for L in grid:
        gains = [
            DominationGains(n=n, L=L, a=_own(s.controller, "a"), c=_own(s.controller, "c"))
            for n, s in zip(scenario.orders, scenario.subsystems, strict=True)
        ]
        rho = fastest_linear_mode(gains)
        need = EXPLICIT_CALLS_PER_STIFFNESS * nominal.horizon * rho
        if need > RULE_MAX_NFEV:  # and every larger L is stiffer still (rho grows like L)
            raise GainRuleError(
                f"{scenario.name}: the nominal domination loop is too stiff for the gain rule "
                f"from L = {L:g} on (linear modes up to {rho:.3g} 1/s: at least {need:.2g} "
                f"right-hand-side calls, the rule allows {RULE_MAX_NFEV:,}); tried "
                f"{tried or 'no smaller L'}; give L explicitly in the scenario"
            )
        result = simulate(
            nominal.with_gains(gains),
            backend="reference",  # the rule's L as measured on the SciPy path
            rtol=RULE_RTOL,
            atol=RULE_ATOL,
            divergence_bound=RULE_BOUND,
            max_nfev=RULE_MAX_NFEV,
        )
        if nominal_is_stable(result):
            return float(L)
        tried.append(L)
    raise GainRuleError(
        f"{scenario.name}: no L in {list(grid)} stabilises the nominal loop (phi = 1) under "
        "the domination controller; give L explicitly in the scenario"
    )


def fastest_linear_mode(gains: list[DominationGains]) -> float:
    """Largest |eigenvalue| of the linear part of the domination loop (docs/method.md §6):
    observer and feedback poles, ``L`` times the roots of ``s^n + a_1 s^(n-1) + ... + a_n``
    and of ``s^n + c_n s^(n-1) + ... + c_1``. A lower bound of the loop's stiffness."""
    rho = 0.0
    for g in gains:
        for poly in ([1.0, *g.a], [1.0, *reversed(g.c)]):
            rho = max(rho, g.L * float(np.max(np.abs(np.roots(poly)))))
    return rho


def _own(gains, name):
    return getattr(gains, name) if isinstance(gains, DominationGains) else None
