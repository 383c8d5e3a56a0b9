"""``pendulum_ring(N)``: Example 2's spring-coupled inverted pendulums, closed into a ring.

Pendulum ``i`` (``x_{i,1} = theta_i``, ``x_{i,2} = dtheta_i/dt``) hangs from springs to its two
neighbours ``i-1`` and ``i+1`` (indices mod N), with Example 2's physics (54)–(56)
(docs/method.md §5):

    psi_{i,1} = 0
    psi_{i,2} = (g/l_m) sin x_{i,1} + (c_{i-1}/m_i)(S_{i-1} - S_i) + (c_i/m_i)(S_{i+1} - S_i)
    S_i = sin(x_{i,1}) cos(x_{i,1}),   c_i = K_i l_p^2 / l_m^2  (spring between i and i+1)
    phi_i(t) = 1 + A (sin(3t + theta_i) + sin(t + theta_i))

Masses cycle through Example 2's ``m = (0.2, 0.4, 0.3)`` kg, spring constants through
``K = (1, 1.2)``, initial states through Example 2's ``x_i(0)``; the phase offsets ``theta_i``
are uniform on [0, 2 pi) from ``seed``. Gains are Example 2's (D = 2, b = (2, 1),
alpha = (4, 1.5), kappa = 0.01, delta = 1, rho = 50, sigma = 1e-5) with the A2 bounds
``k_{i,2} = g/l_m + (c_{i-1} + c_i)/m_i`` of (56) generalised to two neighbours.

Each psi names only its own angle and its two neighbours', so the interconnection is sparse:
the compiled path (:mod:`resilient_dsc.sim.compiled`) evaluates all N of them with one
generated loop over neighbour-index and parameter tables.
"""

from __future__ import annotations

import math

import numpy as np

from .._gcpause import gc_paused
from ..control.gains import ProposedGains
from ..expr import Binary, Call, Expr, Num, Var, parse
from ..model.plant import SubsystemModel
from .schema import Scenario, SubsystemSpec

G, L_M, L_P = 9.8, 9.0, 3.0  #: gravity (m/s^2), pendulum and spring-attachment lengths (m)
MASSES = (0.2, 0.4, 0.3)  #: m_i cycle (kg), Example 2
SPRINGS = (1.0, 1.2)  #: K_i cycle (N/m), Example 2
X0 = ((0.7, 0.0), (0.5, 0.4), (0.8, 0.3))  #: x_i(0) cycle, Example 2
PHI_AMPLITUDE = 0.44  #: A of phi_i (Example 2's phi_1): phi_i in [1 - 2A, 1 + 2A]


def _f(v: float) -> str:
    return repr(float(v))


def _sc(x: Var) -> Expr:
    """``sin(x)*cos(x)``."""
    return Binary("*", Call("sin", (x,)), Call("cos", (x,)))


def psi2_tree(gl: float, cl: float, cr: float, own: str, lft: str, rgt: str) -> Expr:
    """Tree of ``gl*sin(own) + cl*(sin(lft)*cos(lft) - S_own) + cr*(sin(rgt)*cos(rgt) - S_own)``
    with ``S_own = sin(own)*cos(own)`` (left-associative, as parsed)."""
    o, lv, rv = Var(own), Var(lft), Var(rgt)
    first = Binary("*", Num(float(gl)), Call("sin", (o,)))
    left = Binary("*", Num(float(cl)), Binary("-", _sc(lv), _sc(o)))
    right = Binary("*", Num(float(cr)), Binary("-", _sc(rv), _sc(o)))
    return Binary("+", Binary("+", first, left), right)


def phi_tree(amplitude: float, theta: float) -> Expr:
    """Tree of ``1 + A*(sin(3*t + theta) + sin(t + theta))``."""
    t, th = Var("t"), Num(float(theta))
    s3 = Call("sin", (Binary("+", Binary("*", Num(3.0), t), th),))
    s1 = Call("sin", (Binary("+", t, th),))
    return Binary("+", Num(1.0), Binary("*", Num(float(amplitude)), Binary("+", s3, s1)))


@gc_paused()  # 10^4 trees and gain records: no cycles for the collector to find
def pendulum_ring(
    N: int,
    *,
    seed: int = 0,
    phi_amplitude: float = PHI_AMPLITUDE,
    horizon: float = 20.0,
    output_step: float = 0.01,
) -> Scenario:
    """A ring of ``N >= 2`` spring-coupled inverted pendulums with the proposed controller.

    Parameters
    ----------
    N : int
        Number of pendulums (subsystems), each of order 2.
    seed : int
        Seed of the phase offsets theta_i of phi_i(t).
    phi_amplitude : float
        ``A`` in ``phi_i = 1 + A (sin(3t + theta_i) + sin(t + theta_i))``; ``0 <= A < 0.5``
        keeps ``phi_i > 0`` (A3).
    horizon, output_step : float
        Simulated time T and output grid step (s).
    """
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 2:
        raise ValueError(f"N must be an integer >= 2, got {N!r}")
    if not (horizon > 0 and 0 < output_step <= horizon):
        raise ValueError(
            f"need horizon > 0 and 0 < output_step <= horizon, got {horizon}, {output_step}"
        )
    if not 0 <= phi_amplitude < 0.5:
        raise ValueError(
            f"phi_amplitude must be in [0, 0.5) so that phi_i > 0 (A3), got {phi_amplitude}"
        )
    N = int(N)
    theta = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, N)
    c = [SPRINGS[i % len(SPRINGS)] * L_P**2 / L_M**2 for i in range(N)]  # spring i -- i+1
    gl = _f(G / L_M)
    zero = parse("0")
    subs = []
    for i in range(N):
        left, right = (i - 1) % N, (i + 1) % N
        m = MASSES[i % len(MASSES)]
        own, lft, rgt = f"x{i + 1}_1", f"x{left + 1}_1", f"x{right + 1}_1"
        S_own = f"sin({own})*cos({own})"
        psi2 = (
            f"{gl}*sin({own})"
            f" + {_f(c[left] / m)}*(sin({lft})*cos({lft}) - {S_own})"
            f" + {_f(c[i] / m)}*(sin({rgt})*cos({rgt}) - {S_own})"
        )
        th = _f(theta[i])
        phi = f"1 + {_f(phi_amplitude)}*(sin(3*t + {th}) + sin(t + {th}))"
        # the trees the safe parser makes of these two texts (a test checks they are equal),
        # built directly: parsing 2 N texts would cost seconds for N = 10^4 (and
        # scenario_from_dict's per-subsystem variable sets, holding all N first states, O(N^2))
        model = SubsystemModel(
            x0=X0[i % len(X0)],
            psi=(zero, psi2_tree(G / L_M, c[left] / m, c[i] / m, own, lft, rgt)),
            sensitivity=phi_tree(phi_amplitude, theta[i]),
        )
        gains = ProposedGains(
            D=2.0,
            b=(2.0, 1.0),
            alpha=(4.0, 1.5),
            kappa=0.01,
            delta=1.0,
            rho=50.0,
            sigma=1e-5,
            k=(0.0, G / L_M + (c[left] + c[i]) / m),
        )
        subs.append(SubsystemSpec(model, gains, ("0", psi2), phi))
    return Scenario(
        name=f"ring{N}",
        subsystems=tuple(subs),
        horizon=float(horizon),
        output_step=float(output_step),
        description=f"ring of {N} spring-coupled inverted pendulums (Example 2 physics), "
        f"seed {seed}",
        source=f"ring:{N}",
    )


__all__ = ["pendulum_ring"]
