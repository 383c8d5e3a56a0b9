"""What Theorem 1 asks of the gains: omega_{i,1} (12), omega_{i,2} (14), the conditions.

Every condition of docs/method.md §4 is a strict inequality ``value > required`` (the margins
``(*)`` are positive constants). :func:`theorem_conditions` evaluates each one that the gains alone
decide; the filter condition ``1/kappa_{i,j} = M_{Phi,i,j}^2/(2 iota_{i,j}) + 1/2 +
kappa_{i,j}*`` depends on the bound ``M_{Phi,i,j}`` of ``Phi_{i,j}`` on a compact set the paper
never computes, so it is reported as *not evaluable* (``holds = None``) next to its necessary
part ``1/kappa_{i,j} > 1/2``, which is evaluable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: atanh(1/sqrt 2) = 0.8814: |z| <= this * delta  <=>  1 - 2 tanh^2(z/delta) >= 0 (Case II)
CASE2_FACTOR = math.atanh(1.0 / math.sqrt(2.0))

KAPPA_NOT_EVALUABLE = (
    "needs M_Phi,i,j (bound of Phi_i,j on the compact set Omega_i,j of the proof) and the "
    "free constant iota_i,j > 0; neither is given by the paper nor computable from the gains"
)


def omega1(k: Sequence[float], P_norm: float, N: int) -> float:
    """``omega_{i,1}`` of (12).

    ``sum_{j=1..n} k_j N ||P||^2 + sum_{m=2..n} sum_{j=m..n} k_j ||P||^2
    + 2 sum_{m=2..n} sum_{j=m..n} k_j ||P||``, with ``N`` the number of subsystems and
    ``P_norm = ||P_s||`` (spectral). It does not depend on ``D_i``.
    """
    k = np.asarray(k, dtype=float)
    n = k.size
    tail = sum(float(k[m:].sum()) for m in range(1, n))  # sum_{m=2..n} sum_{j=m..n} k_j
    return float(k.sum() * N * P_norm**2 + tail * P_norm**2 + 2.0 * tail * P_norm)


def omega2(D: float, P_norm: float, B_norm: float) -> float:
    """``omega_{i,2} = 2 D_i ||P_s||^2 ||B_s||^2`` of (14)."""
    return float(2.0 * D * P_norm**2 * B_norm**2)


def D_min_theorem(omega_1: float) -> float:
    """``4 omega_{i,1}``: the infimum of ``D_i = 4 (omega_{i,1} + D_i*)`` over ``D_i* > 0``.

    Theorem 1 needs ``D_i > 4 omega_{i,1}`` strictly; this value itself is not enough.
    """
    return 4.0 * float(omega_1)


def case2_z_bound(delta: float) -> float:
    """Half-width of the Case-II set ``|z_{i,n}| <= 0.8814 delta_i`` (docs/method.md §4)."""
    return CASE2_FACTOR * float(delta)


@dataclass(frozen=True)
class Condition:
    """One sufficient condition ``value > required`` (``holds = None``: not evaluable)."""

    name: str  #: e.g. ``"D > 4*omega1"``
    value: float | None  #: the gain's value (None if not evaluable)
    required: float | None  #: the bound it must exceed (strictly)
    holds: bool | None  #: None: cannot be decided from the data (see ``note``)
    note: str = ""  #: where the condition comes from, or why it is not evaluable

    @property
    def margin(self) -> float | None:
        """``value - required`` (> 0 when the condition holds), None if not evaluable."""
        if self.value is None or self.required is None:
            return None
        return float(self.value - self.required)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "holds": self.holds,
            "value": self.value,
            "required": self.required,
            "margin": self.margin,
            "note": self.note,
        }


def _gt(name: str, value: float, required: float, note: str) -> Condition:
    return Condition(name, float(value), float(required), bool(value > required), note)


def theorem_conditions(
    D: float,
    alpha: Sequence[float],
    kappa: Sequence[float],
    omega_1: float,
    max_pole_real: float,
) -> list[Condition]:
    """Every Theorem 1 / Remark 5 condition of docs/method.md §4 for one subsystem, in paper order.

    Parameters
    ----------
    D, alpha, kappa : the subsystem's ``D_i``, ``alpha_{i,1..n}``, ``kappa_{i,2..n}``
    omega_1 : ``omega_{i,1}`` of (12)
    max_pole_real : largest real part of the eigenvalues of ``A_s`` (Remark 5 (i))
    """
    n = len(alpha)
    conds = [
        Condition(
            "A_s Hurwitz: -max Re(pole) > 0",
            float(-max_pole_real),
            0.0,
            bool(max_pole_real < 0),
            "Remark 5 (i); value shown is -max Re(pole of A_s)",
        ),
        _gt("D > 4*omega1", D, D_min_theorem(omega_1), "Theorem 1: D_i = 4(omega_i,1 + D_i*)"),
        _gt("alpha_1 > D + 1", alpha[0], D + 1.0, "Theorem 1: alpha_i,1 = D_i + 1 + alpha_i,1*"),
    ]
    for j in range(2, n):
        conds.append(
            _gt(f"alpha_{j} > 3/2", alpha[j - 1], 1.5, "Theorem 1: alpha_i,j = 3/2 + alpha_i,j*")
        )
    conds.append(
        _gt(f"alpha_{n} > 1/2", alpha[n - 1], 0.5, "Theorem 1 (Case I): alpha_i,n = 1/2 + alpha*")
    )
    for j, kap in enumerate(kappa, 2):
        conds.append(
            _gt(
                f"1/kappa_{j} > 1/2",
                1.0 / kap,
                0.5,
                "necessary part of 1/kappa_i,j = M_Phi^2/(2 iota) + 1/2 + kappa*",
            )
        )
        conds.append(
            Condition(
                f"1/kappa_{j} > M_Phi^2/(2 iota) + 1/2", None, None, None, KAPPA_NOT_EVALUABLE
            )
        )
    return conds
