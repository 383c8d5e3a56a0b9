"""Baseline: a plain SciPy script, written straight from docs/method.md §3, §5.

It does not use resilient_dsc.

``solve_ivp(RK45, rtol=1e-6, atol=1e-9)`` on a Python right-hand side, for the paper's
Example 1 and Example 2 with the proposed controller. This is what the compiled path is
measured against (``resilient-dsc bench``); run it alone with
``python benchmarks/baseline_scipy.py``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

RTOL = 1e-6
ATOL = 1e-9  # gives the issue's ~69,000 RHS calls for Example 1


def _dsc(n, D, b, alpha, kappa, delta, rho, sigma, k, y, s, ds):
    """Observer (3), filters (16), laws (25), (30), (35), adaptation (26).

    ``s = [xh_1..n, nubar_2..n, Pihat]``; writes ``ds``, returns ``u``.
    """
    pihat = s[2 * n - 1]
    e = y - s[0]
    nu = -(alpha[0] + pihat) * y
    for p in range(2, n):
        nub = s[n + p - 2]
        filt = (nu - nub) / kappa
        ds[n + p - 2] = filt
        nu = -alpha[p - 1] * (s[p - 1] - nub) - D**p * b[p - 1] * e + filt
    nub = s[2 * n - 2]
    filt = (nu - nub) / kappa
    ds[2 * n - 2] = filt
    zn = s[n - 1] - nub
    H = sum(
        sum(k[j - 1] for j in range(m, n + 1)) * s[m - 1] ** 2 / D ** (2 * m - 2)
        for m in range(2, n + 1)
    )
    w = zn / delta
    t2z = math.tanh(w) ** 2 / zn if zn != 0 else 0.0
    u = -alpha[n - 1] * zn - 2.0 * t2z * H - D**n * b[n - 1] * e + filt
    for j in range(1, n):
        ds[j - 1] = s[j] + D**j * b[j - 1] * e
    ds[n - 1] = u + D**n * b[n - 1] * e
    ds[2 * n - 1] = rho * (y * y - sigma * pihat)
    return u


def _init(n, D, b, alpha, y0):
    s = [0.0] * (2 * n)
    e = y0
    nu = -alpha[0] * y0
    s[n] = nu
    for p in range(2, n):
        nu = -alpha[p - 1] * (0.0 - s[n + p - 2]) - D**p * b[p - 1] * e
        s[n + p - 1] = nu
    return s


def example1_rhs(t, X):
    x = X[:6]
    c1, c2 = list(X[6:12]), list(X[12:18])
    phi1 = 1 + 0.28 * math.cos(12 * t)
    phi2 = 1 + 0.48 * math.sin(10 * t)
    d1, d2 = [0.0] * 6, [0.0] * 6
    u1 = _dsc(
        3, 3.0, (3, 3, 1), (5, 4.5, 7.5), 0.01, 1.0, 50.0, 1e-5, (0.7, 1.3, 5), phi1 * x[0], c1, d1
    )
    u2 = _dsc(
        3, 3.0, (3, 3, 1), (5, 6.5, 7.5), 0.01, 1.0, 50.0, 1e-5, (1, 2, 3), phi2 * x[3], c2, d2
    )
    x11, x12, x13, x21, x22, x23 = x
    dx = [
        x12 + 0.7 * math.sin(x11**2) * x21 + 0.3 * x11,
        x13 + 1.3 * math.log(1 + x11**2) + math.sin(t + u1**2) * x12,
        u1 + x11 * math.sin(x21**2 * t) / ((1 - 2 * x13) ** 2 + x13**2),
        x22 + 0.3 * math.cos(2 + u2) * x21 + math.sin(t) * x11,
        x23 + math.sin(x11**2) * x21 / ((1 - x22) ** 2 + x22**2),
        u2 + x11 + math.sin(3 * t) * math.log(1 + x22**4),
    ]
    return dx + d1 + d2


def example1_x0():
    x = [0.4, 0.4, 0.0, 0.3, 0.3, 0.1]
    phi1, phi2 = 1 + 0.28, 1.0
    return (
        x
        + _init(3, 3.0, (3, 3, 1), (5, 4.5, 7.5), phi1 * x[0])
        + _init(3, 3.0, (3, 3, 1), (5, 6.5, 7.5), phi2 * x[3])
    )


G, LM, LP, K1, K2, M = 9.8, 9.0, 3.0, 1.0, 1.2, (0.2, 0.4, 0.3)
C1, C2 = K1 * LP**2 / LM**2, K2 * LP**2 / LM**2
K22 = (G / LM + C1 / M[0], G / LM + (C1 + C2) / M[1], G / LM + C2 / M[2])


def example2_rhs(t, X):
    th = (X[0], X[2], X[4])
    om = (X[1], X[3], X[5])
    phi = (
        1 + 0.44 * (math.sin(3 * t) + math.sin(t)),
        1 + 0.31 * (math.cos(3 * t) + math.cos(t)),
        1 + 0.57 * math.sin(t),
    )
    S = [math.sin(a) * math.cos(a) for a in th]
    psi = (
        G / LM * math.sin(th[0]) + C1 / M[0] * (S[1] - S[0]),
        G / LM * math.sin(th[1]) + C1 / M[1] * (S[0] - S[1]) + C2 / M[1] * (S[2] - S[1]),
        G / LM * math.sin(th[2]) + C2 / M[2] * (S[1] - S[2]),
    )
    out = [0.0] * 18
    for i in range(3):
        s = list(X[6 + 4 * i : 10 + 4 * i])
        ds = [0.0] * 4
        u = _dsc(
            2, 2.0, (2, 1), (4, 1.5), 0.01, 1.0, 50.0, 1e-5, (0.0, K22[i]), phi[i] * th[i], s, ds
        )
        out[2 * i] = om[i]
        out[2 * i + 1] = u + psi[i]
        out[6 + 4 * i : 10 + 4 * i] = ds
    return out


def example2_x0():
    x = [0.7, 0.0, 0.5, 0.4, 0.8, 0.3]
    phi0 = (1.0, 1 + 0.31 * 2, 1.0)
    out = list(x)
    for i in range(3):
        out += _init(2, 2.0, (2, 1), (4, 1.5), phi0[i] * x[2 * i])
    return out


PROBLEMS = {"example1": (example1_rhs, example1_x0), "example2": (example2_rhs, example2_x0)}


def run(name: str, T: float = 20.0, h: float = 0.01, full: bool = False):
    """One baseline run; returns (wall seconds, nfev, final state), or with ``full`` the
    sampled closed-loop states (n_states, K) on ``0, h, ..., T`` instead of the final one
    (state order: plant x, then per subsystem xhat, nubar, Pihat)."""
    rhs, x0 = PROBLEMS[name]
    t_eval = np.linspace(0.0, T, int(round(T / h)) + 1)
    start = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, T), x0(), method="RK45", rtol=RTOL, atol=ATOL, t_eval=t_eval)
    return time.perf_counter() - start, sol.nfev, (sol.y if full else sol.y[:, -1])


if __name__ == "__main__":
    for name in PROBLEMS:
        wall, nfev, _ = run(name)
        print(f"{name}: {wall:.3f} s, {nfev} RHS calls")
