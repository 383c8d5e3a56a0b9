"""Coefficients and entry points of the compiled Rosenbrock-W integrator (``rosenbrock_src``).

ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761-787): 4 stages, order 3, embedded order 2,
L-stable, stiffly accurate, order 3 for *any* Jacobian approximation (a W-method), so the
compiled driver reuses one finite-difference Jacobian over several steps.
"""

from __future__ import annotations

import numpy as np

from ...integrators import MAX_DENSE_STATES, check_dense_size, driver_entry  # re-exported
from .contract import RosenbrockTableau

#: methods of ``rosenbrock_src`` (the compiled backend's stiff integrators)
ROSENBROCK_METHODS = ("ROS34PW2",)

#: accepted steps between two finite-difference Jacobians (and after every rejected step)
JACOBIAN_AGE = 10

_GAMMA = 0.435866521508459
_ALPHA = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [0.87173304301691801, 0.0, 0.0, 0.0],
        [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]
)
_GAMMA_M = np.array(
    [
        [_GAMMA, 0.0, 0.0, 0.0],
        [-0.87173304301691801, _GAMMA, 0.0, 0.0],
        [-0.90338057013044082, 0.054180672388095326, _GAMMA, 0.0],
        [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, _GAMMA],
    ]
)
_B = np.array([0.24212380706095346, -1.2232505839045147, 1.5452602553351020, _GAMMA])
_BHAT = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])


def rosenbrock_tableau(method: str = "ROS34PW2", jac_age: int = JACOBIAN_AGE) -> RosenbrockTableau:
    """The record ``(A, CM, m, me, a, g, gamma, error_order, jac_age)`` of the transformed form.

    With ``Gamma`` the lower-triangular gamma matrix: ``A = alpha Gamma^-1``,
    ``CM = diag(1/gamma) - Gamma^-1``, ``m = b Gamma^-1``, ``me = (b - bhat) Gamma^-1``,
    ``a_i = sum_j alpha_ij`` (stage times), ``g_i = sum_j gamma_ij`` (df/dt term).
    """
    if method not in ROSENBROCK_METHODS:
        raise ValueError(f"not a Rosenbrock method: {method!r}")
    gi = np.linalg.inv(_GAMMA_M)
    return RosenbrockTableau(
        A=np.ascontiguousarray(_ALPHA @ gi),
        CM=np.ascontiguousarray(np.diag(np.diag(gi)) - gi),
        m=_B @ gi,
        me=(_B - _BHAT) @ gi,
        a=_ALPHA.sum(axis=1),
        g=_GAMMA_M.sum(axis=1),
        gamma=float(_GAMMA),
        error_order=2.0,
        jac_age=int(jac_age),
    )


__all__ = [
    "JACOBIAN_AGE",
    "MAX_DENSE_STATES",
    "ROSENBROCK_METHODS",
    "check_dense_size",
    "driver_entry",
    "rosenbrock_tableau",
]
