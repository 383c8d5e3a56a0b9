"""The control laws as plain array code: the single source of the math.

Every function here takes scalars and 1-D float arrays only, allocates nothing and calls
only :mod:`math`, so the reference path calls them directly and the compiled path wraps the
very same functions in ``numba.njit`` (ARCHITECTURE: one source of truth).

State layout of the proposed controller of order ``n`` (length ``2n``)::

    state[0:n]       xh_{i,1..n}       observer (3)
    state[n:2n-1]    nubar_{i,2..n}    filters (16)
    state[2n-1]      Pihat_i           adaptation (26)

State layout of the domination controller (length ``n``): ``xh_{i,1..n}``.
Index conventions: arrays are 0-based, the paper's ``b_{i,j}`` is ``b[j-1]``.
"""

from __future__ import annotations

import math

SMALL_W = 1e-4  #: below |z/delta| the series of tanh(w)/w is used (error < 1e-17 relative)


def tanh2_over_z(z: float, delta: float) -> float:
    """``(1/z) tanh^2(z/delta)``, exact and smooth through ``z = 0`` (35).

    Written as ``tanh(w) * (tanh(w)/w) / delta`` with ``w = z/delta``; ``tanh(w)/w`` uses its
    Taylor series ``1 - w^2/3 + 2 w^4/15`` for ``|w| < SMALL_W``, so there is neither a division
    by zero nor a branch jump: at ``z = 0`` the value is 0, the limit of (35).
    """
    w = z / delta
    th = math.tanh(w)
    if abs(w) < SMALL_W:
        w2 = w * w
        ratio = 1.0 - w2 / 3.0 + 2.0 * w2 * w2 / 15.0
    else:
        ratio = th / w
    return th * ratio / delta


def H_term(n: int, D: float, kbar, xh) -> float:
    """``H_i(xh_i) = sum_{m=2..n} sum_{j=m..n} k_{i,j} xh_{i,m}^2 / D_i^{2m-2}`` (21), (35).

    ``kbar[m-1] = sum_{j=m..n} k_{i,j}``.
    """
    total = 0.0
    d2 = D * D
    scale = 1.0
    for m in range(2, n + 1):
        scale *= d2  # D^{2m-2}
        v = xh[m - 1]
        total += kbar[m - 1] * v * v / scale
    return total


def dsc_init(n: int, D: float, b, alpha, y0: float, xh0, Pihat0: float, state) -> None:
    """Initial controller state (docs/method.md §3): ``xh(0) = xh0``, ``Pihat(0) = Pihat0`` and
    ``nubar_{i,j}(0) = nu_{i,j}(0)`` in order j = 2..n, the filter terms being zero at t = 0."""
    for j in range(n):
        state[j] = xh0[j]
    state[2 * n - 1] = Pihat0
    e = y0 - xh0[0]
    nu = -(alpha[0] + Pihat0) * y0  # nu_2 of (25)
    Dp = D
    state[n] = nu
    for p in range(2, n):  # nu_{p+1} of (30), with (nu_p - nubar_p)/kappa_p = 0
        Dp *= D
        zp = xh0[p - 1] - state[n + p - 2]
        nu = -alpha[p - 1] * zp - Dp * b[p - 1] * e
        state[n + p - 1] = nu


def dsc_rhs(
    n: int,
    D: float,
    b,
    alpha,
    kappa,
    delta: float,
    rho: float,
    sigma: float,
    kbar,
    y: float,
    state,
    dstate,
) -> float:
    """One evaluation of the local controller: returns ``u_i`` of (35), writes d state / dt.

    Implements, with ``e = y_i - xh_{i,1}``:

    * surfaces (15): ``z_1 = y``, ``z_j = xh_j - nubar_j``;
    * virtual laws (25), (30): ``nu_2 = -(alpha_1 + Pihat) z_1``,
      ``nu_{p+1} = -alpha_p z_p - D^p b_p e + (nu_p - nubar_p)/kappa_p``;
    * filters (16): ``d nubar_j/dt = (nu_j - nubar_j)/kappa_j``;
    * actual law (35): ``u = -alpha_n z_n - 2 tanh^2(z_n/delta)/z_n H - D^n b_n e
      + (nu_n - nubar_n)/kappa_n`` (smooth through ``z_n = 0``, see :func:`tanh2_over_z`);
    * observer (3) and adaptation (26): ``d Pihat/dt = rho (z_1^2 - sigma Pihat)``.

    Only ``y`` (and the controller's own ``state``) enters: decentralisation (A1).
    """
    pihat = state[2 * n - 1]
    e = y - state[0]
    nu = -(alpha[0] + pihat) * y  # nu_2 (25)
    Dp = D
    for p in range(2, n):  # p = 2..n-1: filter of nu_p, then nu_{p+1} (30)
        Dp *= D
        nub = state[n + p - 2]
        filt = (nu - nub) / kappa[p - 2]
        dstate[n + p - 2] = filt
        zp = state[p - 1] - nub
        nu = -alpha[p - 1] * zp - Dp * b[p - 1] * e + filt
    Dn = Dp * D
    nub = state[2 * n - 2]
    filt = (nu - nub) / kappa[n - 2]
    dstate[2 * n - 2] = filt
    zn = state[n - 1] - nub
    H = H_term(n, D, kbar, state)
    u = -alpha[n - 1] * zn - 2.0 * tanh2_over_z(zn, delta) * H - Dn * b[n - 1] * e + filt
    Dj = 1.0
    for j in range(n - 1):  # observer (3)
        Dj *= D
        dstate[j] = state[j + 1] + Dj * b[j] * e
    dstate[n - 1] = u + Dn * b[n - 1] * e
    dstate[2 * n - 1] = rho * (y * y - sigma * pihat)  # (26), z_1 = y
    return u


def domination_init(n: int, xh0, state) -> None:
    """Initial observer state of the domination controller (docs/method.md §6)."""
    for j in range(n):
        state[j] = xh0[j]


def domination_rhs(n: int, L: float, a, c, y: float, state, dstate) -> float:
    """Domination controller of ref. [27] (docs/method.md §6): returns ``u_i``, writes d xh / dt.

    ``u = -sum_{j=1..n} L^{n-j+1} c_j xh_j``; observer
    ``d xh_j/dt = xh_{j+1} + L^j a_j (y - xh_1)``, ``d xh_n/dt = u + L^n a_n (y - xh_1)``.
    """
    e = y - state[0]
    u = 0.0
    Lp = 1.0
    for j in range(n, 0, -1):  # L^{n-j+1} for j = n..1
        Lp *= L
        u -= Lp * c[j - 1] * state[j - 1]
    Lj = 1.0
    for j in range(n - 1):
        Lj *= L
        dstate[j] = state[j + 1] + Lj * a[j] * e
    dstate[n - 1] = u + Lj * L * a[n - 1] * e
    return u
