"""Starting gains from the plant alone, and the default uncertainty box from its sensitivities.

**The starting-gain rule** (docs/design-workflow.md), for every subsystem without gains of its
own, from the plant (1) and the A2 estimate that ``check`` computes (docs/method.md §1):

1. ``k_{i,m} = (1 + K_MARGIN) k_estimated_{i,m}``: the sampled A2 constant of ``psi_{i,m}``
   on ``check``'s box (``t`` in [0, T], ``x_{i,j}`` in +-max(1, 2|x_{i,j}(0)|), ``|u_i| <=
   u_max``), with the margin ``check --suggest`` uses;
2. ``b_i = (C(n,1), ..., C(n,n))``: the observer polynomial ``(s + 1)^n`` of (3), so every
   pole of the observer error (4) sits at ``-D_i`` (pole placement);
3. one closed-loop bandwidth for the whole plant, set by its strongest coupling,
   ``lambda = max(LAMBDA_MIN, 1 + 2 max_i sum_m k_{i,m})``: ``alpha_{i,j} = lambda``
   (each error surface (15) of the DSC decays at ``-alpha_{i,j}`` once the filters have
   settled) and ``D_i = lambda`` (observer as fast as the loop);
4. filters ten times faster than the loop: ``kappa_{i,j} = min(KAPPA_MAX, 1 / (10 lambda))`` (16);
5. adaptation from the orders: ``rho_i = RHO_PER_STATE * max_i n_i`` (one value for all, so the
   study can tune it as one parameter), ``sigma_i = SIGMA`` (26); ``delta_i = 1`` (35).

Theorem 1's sufficient gains (``check --suggest``) are far larger (``D_i = 4(omega_{i,1} +
D*)``); the starting gains are meant to run, the search and the falsifier then move them.

**The default uncertainty box**: ``phi_i(t) = 1 + a sin(w t + p_i)`` with ``a`` in
``[0, min(A_MAX, AMP_FACTOR max_i a_i)]`` where ``a_i = max(phi_max_i - 1, 1 - phi_min_i)`` is
how far the given ``phi_i`` strays from 1, ``w`` log-uniform in ``[w_lo / FREQ_FACTOR,
w_hi FREQ_FACTOR]`` around the given frequencies ``w_i = max|dphi_i/dt| / ((phi_max_i -
phi_min_i) / 2)`` (exact for a sine), ``p_i`` uniform in ``[0, 2 pi]``, ``x(0)`` scaled by
``[0.5, 1.5]``. The extremes come from the A3 check (:func:`resilient_dsc.theory.check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..control.gains import ProposedGains, binomial_row
from ..scenarios import Scenario
from ..theory import check

K_MARGIN = 0.1  #: relative margin over the A2 estimate (as check --suggest)
LAMBDA_MIN = 2.0  #: smallest closed-loop bandwidth of the rule (1/s)
KAPPA_MAX = 0.05  #: largest filter time constant (s)
RHO_PER_STATE = 10.0  #: rho_i = this times the largest order
SIGMA = 1e-4  #: sigma-modification of (26)
U_MAX_DEFAULT = 20.0  #: |u_i| range of the A2 box when the user gives none
A_MAX = 0.9  #: largest sensitivity amplitude of the default box (A3: phi_i > 0)
AMP_FACTOR = 1.5  #: the box's amplitude reaches this times the given phi_i's
FREQ_FACTOR = 3.0  #: the box's frequencies reach this factor beyond the given phi_i's
FLAT_FREQUENCIES = (0.5, 5.0)  #: rad/s, when every given phi_i is constant
FLAT_AMPLITUDE = 0.2  #: amplitude bound when every given phi_i is constant
TWO_PI = 6.283185307179586


@dataclass(frozen=True)
class StartingGains:
    """The starting gains, how they were derived and what ``check`` says about them."""

    gains: tuple[ProposedGains, ...]
    derived: tuple[bool, ...]  #: subsystem i's gains came from the rule (not the file)
    k_estimated: tuple[tuple[float, ...], ...]
    bandwidth: float  #: lambda of the rule
    u_max: float  #: |u_i| range of the A2 box
    rule: tuple[str, ...]  #: one line per step of the rule, with the numbers

    def scenario(self, plant: Scenario) -> Scenario:
        return plant.with_gains(list(self.gains))


def starting_gains(
    plant: Scenario,
    given: tuple[bool, ...],
    *,
    u_max: float | None = None,
    samples: int = 1024,
    starts: int = 4,
) -> StartingGains:
    """Gains for every subsystem of ``plant`` without its own (``given[i-1]`` False)."""
    umax = float(u_max) if u_max is not None else U_MAX_DEFAULT
    rep = check(plant, u_max=umax, samples=samples, starts=starts)
    k_est = tuple(tuple(float(x) for x in s.k_estimated) for s in rep.subsystems)
    for i, ks in enumerate(k_est, 1):
        for m, v in enumerate(ks, 1):
            if not math.isfinite(v):
                from ..errors import InputError

                raise InputError(
                    f"{plant.source}: subsystems[{i}].psi[{m}]: psi_{i},{m} is not finite "
                    f"somewhere on the A2 box (|u| <= {umax:g}); no k_{i},{m} bounds it"
                )
    ks = [tuple((1.0 + K_MARGIN) * v for v in row) for row in k_est]
    coupling = max(sum(row) for row in ks)
    lam = max(LAMBDA_MIN, 1.0 + 2.0 * coupling)
    kappa = min(KAPPA_MAX, 1.0 / (10.0 * lam))
    rho = RHO_PER_STATE * max(plant.orders)
    out = []
    for i, s in enumerate(plant.subsystems):
        if given[i]:
            out.append(s.controller)
            continue
        n = s.model.n
        out.append(
            ProposedGains(
                D=lam,
                b=binomial_row(n, 0),
                alpha=(lam,) * n,
                kappa=(kappa,) * (n - 1),
                delta=1.0,
                rho=rho,
                sigma=SIGMA,
                k=ks[i],
            )
        )
    rule = (
        f"k_i,m = (1 + {K_MARGIN:g}) x the A2 estimate of check on its box "
        f"(|u_i| <= {umax:g}{'' if u_max is not None else ', the default'})",
        "b_i = binomial coefficients: observer polynomial (s + 1)^n_i, error poles at -D_i",
        f"bandwidth lambda = max({LAMBDA_MIN:g}, 1 + 2 x max_i sum_m k_i,m) = {lam:.4g} "
        f"(strongest coupling sum_m k_i,m = {coupling:.4g})",
        f"alpha_i,j = D_i = lambda = {lam:.4g}",
        f"kappa_i,j = min({KAPPA_MAX:g}, 1/(10 lambda)) = {kappa:.4g} s",
        f"rho_i = {RHO_PER_STATE:g} x max n_i = {rho:g}, sigma_i = {SIGMA:g}, delta_i = 1",
    )
    return StartingGains(tuple(out), tuple(not g for g in given), k_est, lam, umax, rule)


def default_uncertainty(plant: Scenario) -> tuple[dict, tuple[str, ...]]:
    """The ``[uncertainty]`` axes around the plant's own ``phi_i`` and how they were chosen."""
    from ..theory.a3 import sensitivity_bounds

    amps, freqs = [], []
    for i, s in enumerate(plant.subsystems, 1):
        b = sensitivity_bounds(s.model.sensitivity, i, plant.horizon, source=plant.source)
        amps.append(max(b.phi_max - 1.0, 1.0 - b.phi_min, 0.0))
        half = 0.5 * (b.phi_max - b.phi_min)
        if half > 1e-9:
            freqs.append(b.dphi_max / half)
    a_given = max(amps)
    a_hi = min(A_MAX, AMP_FACTOR * a_given) if a_given > 1e-9 else FLAT_AMPLITUDE
    if freqs:
        w_lo, w_hi = min(freqs) / FREQ_FACTOR, max(freqs) * FREQ_FACTOR
    else:
        w_lo, w_hi = FLAT_FREQUENCIES
    axes = {
        "phi_amplitude": {"uniform": [0.0, round(a_hi, 4)]},
        "phi_frequency": {"loguniform": [round(w_lo, 4), round(w_hi, 4)]},
        "phi_phase": {"uniform": [0.0, TWO_PI]},
        "x0_scale": {"uniform": [0.5, 1.5]},
    }
    why = (
        f"phi_i(t) = 1 + a sin(w t + p_i): a in [0, {a_hi:.3g}] = min({A_MAX:g}, "
        f"{AMP_FACTOR:g} x {a_given:.3g}, the largest |phi_i - 1| of the given phi_i)",
        f"w log-uniform in [{w_lo:.3g}, {w_hi:.3g}] rad/s: the given phi_i's frequencies "
        + (
            "(" + ", ".join(f"{w:.3g}" for w in freqs) + f") widened by {FREQ_FACTOR:g}x each way"
            if freqs
            else "(none: every phi_i is constant), a default range"
        ),
        "p_i uniform in [0, 2 pi] per subsystem; x_i(0) scaled by a factor in [0.5, 1.5]",
    )
    return axes, why


def with_start(plant: Scenario, start: StartingGains) -> Scenario:
    """The complete scenario of the starting gains (named ``<plant>-start``)."""
    return replace(
        start.scenario(plant),
        name=f"{plant.name}-start",
        description=f"{plant.name} with starting gains derived by resilient-dsc design",
    )
