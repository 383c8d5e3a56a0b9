"""Deliberately plain re-derivation of the laws, written straight from docs/method.md §2, §3, §6.

Shares no code with ``resilient_dsc.control``: 1-based dicts, the textbook formulas, the
explicit branch of (35) at z = 0. Used as the independent reference in the tests.
"""

from __future__ import annotations

import math


def one_based(seq):
    return {j: float(v) for j, v in enumerate(seq, 1)}


def proposed(D, b, alpha, kappa, delta, rho, sigma, k, y, xh, nubar, Pihat):
    """Return (u, dxh, dnubar, dPihat) for the proposed controller; lists are 1-based dicts.

    ``kappa`` and ``nubar`` are dicts over j = 2..n.
    """
    n = len(b)
    e = y - xh[1]
    z = {1: y}
    for j in range(2, n + 1):
        z[j] = xh[j] - nubar[j]
    nu = {2: -alpha[1] * z[1] - Pihat * z[1]}  # (25)
    for p in range(2, n):  # (30)
        nu[p + 1] = -alpha[p] * z[p] - D**p * b[p] * e + (nu[p] - nubar[p]) / kappa[p]
    H = 0.0
    for m in range(2, n + 1):
        for j in range(m, n + 1):
            H += k[j] * xh[m] ** 2 / D ** (2 * m - 2)
    zn = z[n]
    if zn != 0:  # (35)
        u = (
            -alpha[n] * zn
            - (2.0 / zn) * math.tanh(zn / delta) ** 2 * H
            - D**n * b[n] * e
            + (nu[n] - nubar[n]) / kappa[n]
        )
    else:
        u = -(D**n) * b[n] * e + (nu[n] - nubar[n]) / kappa[n]
    dxh = {}
    for j in range(1, n):  # (3)
        dxh[j] = xh[j + 1] + D**j * b[j] * e
    dxh[n] = u + D**n * b[n] * e
    dnubar = {j: (nu[j] - nubar[j]) / kappa[j] for j in range(2, n + 1)}  # (16)
    dPihat = rho * (z[1] ** 2 - sigma * Pihat)  # (26)
    return u, dxh, dnubar, dPihat


def proposed_init(D, b, alpha, y0, xh0, Pihat0):
    """nubar_j(0) = nu_j(0), j = 2..n in order, filter terms zero at t = 0 (docs/method.md §3)."""
    n = len(b)
    e = y0 - xh0[1]
    nubar = {}
    nu2 = -alpha[1] * y0 - Pihat0 * y0
    nubar[2] = nu2
    for p in range(2, n):
        zp = xh0[p] - nubar[p]
        nubar[p + 1] = -alpha[p] * zp - D**p * b[p] * e + 0.0
    return nubar


def domination(L, a, c, y, xh):
    """Return (u, dxh) of the domination controller of docs/method.md §6."""
    n = len(a)
    u = -sum(L ** (n - j + 1) * c[j] * xh[j] for j in range(1, n + 1))
    e = y - xh[1]
    dxh = {j: xh[j + 1] + L**j * a[j] * e for j in range(1, n)}
    dxh[n] = u + L**n * a[n] * e
    return u, dxh


def example2_closed_loop_rhs(t, X):
    """Example 2 (54)-(56) under the proposed controller, by hand from docs/method.md §5.

    X = [x_{1,1}, x_{1,2}, x_{2,1}, x_{2,2}, x_{3,1}, x_{3,2},
         then per subsystem: xh_1, xh_2, nubar_2, Pihat]
    """
    g, lm, lp, K1, K2 = 9.8, 9.0, 3.0, 1.0, 1.2
    m = {1: 0.2, 2: 0.4, 3: 0.3}
    c1, c2 = K1 * lp**2 / lm**2, K2 * lp**2 / lm**2
    th = {i: X[2 * (i - 1)] for i in (1, 2, 3)}
    om = {i: X[2 * (i - 1) + 1] for i in (1, 2, 3)}
    S = {i: math.sin(th[i]) * math.cos(th[i]) for i in (1, 2, 3)}
    psi2 = {
        1: (g / lm) * math.sin(th[1]) + (c1 / m[1]) * (S[2] - S[1]),
        2: (g / lm) * math.sin(th[2]) + (c1 / m[2]) * (S[1] - S[2]) + (c2 / m[2]) * (S[3] - S[2]),
        3: (g / lm) * math.sin(th[3]) + (c2 / m[3]) * (S[2] - S[3]),
    }
    phi = {
        1: 1 + 0.44 * (math.sin(3 * t) + math.sin(t)),
        2: 1 + 0.31 * (math.cos(3 * t) + math.cos(t)),
        3: 1 + 0.57 * math.sin(t),
    }
    k2 = {1: g / lm + c1 / m[1], 2: g / lm + (c1 + c2) / m[2], 3: g / lm + c2 / m[3]}
    dX = [0.0] * 18
    for i in (1, 2, 3):
        base = 6 + 4 * (i - 1)
        xh = {1: X[base], 2: X[base + 1]}
        nubar = {2: X[base + 2]}
        Pihat = X[base + 3]
        y = phi[i] * th[i]
        u, dxh, dnubar, dPi = proposed(
            2.0,
            {1: 2.0, 2: 1.0},
            {1: 4.0, 2: 1.5},
            {2: 0.01},
            1.0,
            50.0,
            1e-5,
            {1: 0.0, 2: k2[i]},
            y,
            xh,
            nubar,
            Pihat,
        )
        dX[2 * (i - 1)] = om[i]
        dX[2 * (i - 1) + 1] = u + psi2[i]
        dX[base], dX[base + 1], dX[base + 2], dX[base + 3] = dxh[1], dxh[2], dnubar[2], dPi
    return dX


def example2_initial_state():
    x0 = [0.7, 0.0, 0.5, 0.4, 0.8, 0.3]
    X = list(x0)
    for i, th0 in zip((1, 2, 3), (0.7, 0.5, 0.8), strict=True):
        phi0 = {1: 1.0, 2: 1 + 0.31 * 2, 3: 1.0}[i]
        y0 = phi0 * th0
        nubar = proposed_init(2.0, {1: 2.0, 2: 1.0}, {1: 4.0, 2: 1.5}, y0, {1: 0.0, 2: 0.0}, 0.0)
        X += [0.0, 0.0, nubar[2], 0.0]
    return X
