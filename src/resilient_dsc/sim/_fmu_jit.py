"""The compiled parts of :mod:`resilient_dsc.sim.fmu_fast` (the source of a generated module).

Not imported as a package module: :func:`resilient_dsc.sim.fmu_fast._make_runner` writes this
text, keyed by the hash of ``control/laws.py``, ``jitlaws.py``, this file and the Numba
version, into the engine's cache folder (:func:`resilient_dsc.sim._fast.modules.load_module`)
and imports it from there, so its ``cache=True`` machine code is compiled once per machine for
every FMU and never outlives a change of the laws (the FMI functions come in as first-class
function values keyed by their signature alone).
"""

from __future__ import annotations

import numba
import numpy as np

from resilient_dsc.sim._fast.jitlaws import domination_rhs, dsc_rhs
from resilient_dsc.sim.fmu_fast import _A as A
from resilient_dsc.sim.fmu_fast import _B as B
from resilient_dsc.sim.fmu_fast import _C as C
from resilient_dsc.sim.fmu_fast import _E as E
from resilient_dsc.sim.fmu_fast import _P as Pd
from resilient_dsc.sim.fmu_fast import (
    BUDGET,
    DIVERGED,
    FAILED,
    FMI,
    MAX_FACTOR,
    MIN_FACTOR,
    NONFINITE,
    OK,
    SAFETY,
)


@numba.njit(error_model="numpy", cache=True)
def loop_rhs(
    fT,
    fS,
    fG,
    fR,
    fD,
    fphi,
    comp,
    t,
    X,
    dX,
    nx,
    kinds,
    ns,
    offs,
    P,
    ovr,
    uvr,
    umax,
    o,
    u,
    phi,
    xb,
    db,
):  # noqa: E501  # pragma: no cover
    N = kinds.size
    fphi(t, phi.ctypes.data)
    s = fT(comp, t)
    if s > 1:
        return 10 + s
    xb[:] = X[:nx]
    s = fS(comp, xb.ctypes.data, nx)
    if s > 1:
        return 20 + s
    s = fG(comp, ovr.ctypes.data, N, o.ctypes.data)
    if s > 1:
        return 30 + s
    for i in range(N):
        n = ns[i]
        a, b = offs[i], offs[i + 1]
        y = phi[i] * o[i]
        p = P[i]
        if kinds[i] == 0:
            ui = dsc_rhs(
                n,
                p[0],
                p[4 : 4 + n],
                p[4 + n : 4 + 2 * n],
                p[4 + 2 * n : 3 + 3 * n],
                p[1],
                p[2],
                p[3],
                p[3 + 3 * n : 3 + 4 * n],
                y,
                X[a:b],
                dX[a:b],
            )
        else:
            ui = domination_rhs(n, p[0], p[1 : 1 + n], p[1 + n : 1 + 2 * n], y, X[a:b], dX[a:b])
        m = umax[i]
        u[i] = m if ui > m else (-m if ui < -m else ui)
    s = fR(comp, uvr.ctypes.data, N, u.ctypes.data)
    if s > 1:
        return 40 + s
    s = fD(comp, db.ctypes.data, nx)
    if s > 1:
        return 50 + s
    dX[:nx] = db
    return 0


@numba.njit(error_model="numpy", cache=True)
def rms(v):  # pragma: no cover
    return np.sqrt(np.sum(v * v) / v.size)


@numba.njit(error_model="numpy", cache=True)
def run(
    fT,
    fS,
    fG,
    fR,
    fD,
    fphi,
    comp,
    X0,
    grid,
    rtol,
    atol,
    max_step,
    bound,
    max_nfev,
    nx,
    kinds,
    ns,
    offs,
    P,
    ovr,
    uvr,
    umax,
    consts,
):  # noqa: E501  # pragma: no cover
    n = X0.size
    N = kinds.size
    G = grid.size
    out = np.empty((G, n))
    out[0] = X0
    o, u = np.zeros(N), np.zeros(N)
    phi = np.empty(N + consts.size)  # phi_i(t) first, then the expressions' numbers
    phi[N:] = consts
    xb, db = np.zeros(max(nx, 1))[:nx], np.zeros(max(nx, 1))[:nx]
    K = np.zeros((7, n))
    t = grid[0]
    t_end = grid[G - 1]
    y = X0.copy()
    f = np.zeros(n)
    nfev = 1
    code = loop_rhs(
        fT,
        fS,
        fG,
        fR,
        fD,
        fphi,
        comp,
        t,
        y,
        f,
        nx,
        kinds,
        ns,
        offs,
        P,
        ovr,
        uvr,
        umax,
        o,
        u,
        phi,
        xb,
        db,
    )  # noqa: E501
    if code:
        return FMI, code, nfev, 0, 1, out, t, y
    # select_initial_step (scipy.integrate._ivp.common), order 4
    scale = atol + np.abs(y) * rtol
    d0, d1 = rms(y / scale), rms(f / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, t_end - t)
    y1 = y + h0 * f
    f1 = np.zeros(n)
    nfev += 1
    code = loop_rhs(
        fT,
        fS,
        fG,
        fR,
        fD,
        fphi,
        comp,
        t + h0,
        y1,
        f1,
        nx,
        kinds,
        ns,
        offs,
        P,
        ovr,
        uvr,
        umax,
        o,
        u,
        phi,
        xb,
        db,
    )  # noqa: E501
    if code:
        return FMI, code, nfev, 0, 1, out, t, y
    d2 = rms((f1 - f) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / 5)
    h_abs = min(100 * h0, h1, t_end - t, max_step)
    filled = 1
    steps = 0
    y_new = np.zeros(n)
    f_new = np.zeros(n)
    ys = np.zeros(n)
    while t < t_end:
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        while not accepted:
            if h_abs < min_step:
                return FAILED, 0, nfev, steps, filled, out, t, y
            t_new = t + h_abs
            if t_new > t_end:
                t_new = t_end
            h = t_new - t
            h_abs = abs(h)
            K[0] = f
            for s in range(1, 6):
                ys[:] = y
                for j in range(s):
                    ys += (A[s, j] * h) * K[j]
                nfev += 1
                code = loop_rhs(
                    fT,
                    fS,
                    fG,
                    fR,
                    fD,
                    fphi,
                    comp,
                    t + C[s] * h,
                    ys,
                    K[s],
                    nx,
                    kinds,
                    ns,
                    offs,
                    P,
                    ovr,
                    uvr,
                    umax,
                    o,
                    u,
                    phi,
                    xb,
                    db,
                )  # noqa: E501
                if code:
                    return FMI, code, nfev, steps, filled, out, t, y
            y_new[:] = y
            for j in range(6):
                y_new += (h * B[j]) * K[j]
            nfev += 1
            code = loop_rhs(
                fT,
                fS,
                fG,
                fR,
                fD,
                fphi,
                comp,
                t + h,
                y_new,
                f_new,
                nx,
                kinds,
                ns,
                offs,
                P,
                ovr,
                uvr,
                umax,
                o,
                u,
                phi,
                xb,
                db,
            )  # noqa: E501
            if code:
                return FMI, code, nfev, steps, filled, out, t, y
            K[6] = f_new
            for k in range(n):
                if not np.isfinite(f_new[k]):
                    return NONFINITE, k, nfev, steps, filled, out, t_new, y_new
            err = np.zeros(n)
            for j in range(7):
                err += E[j] * K[j]
            sc = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
            en = rms(err * h / sc)
            if en < 1:
                factor = MAX_FACTOR if en == 0 else min(MAX_FACTOR, SAFETY * en ** (-0.2))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * en ** (-0.2))
                rejected = True
        steps += 1
        if max_nfev > 0 and nfev > max_nfev:
            return BUDGET, 0, nfev, steps, filled, out, t_new, y_new
        # dense output on the grid points of (t, t_new]
        Q = K.T @ Pd
        while filled < G and grid[filled] <= t_new:
            x = (grid[filled] - t) / h
            xp = x
            acc = np.zeros(n)
            for j in range(4):
                acc += Q[:, j] * xp
                xp *= x
            out[filled] = y + h * acc
            filled += 1
        big = 0.0
        kb = 0
        for k in range(n):
            if abs(y_new[k]) > big or not np.isfinite(y_new[k]):
                big = abs(y_new[k])
                kb = k
                if not np.isfinite(big):
                    break
        t = t_new
        y[:] = y_new
        f[:] = f_new
        if not big <= bound:
            return (
                DIVERGED if np.isfinite(big) else NONFINITE,
                kb,
                nfev,
                steps,
                filled,
                out,
                t,
                y,
            )
    return OK, 0, nfev, steps, filled, out, t, y


@numba.njit(error_model="numpy", cache=True)
def record(fT, fS, fG, fR, fD, fphi, comp, t, X, nx, kinds, ns, offs, P, ovr, uvr, umax, consts):  # noqa: E501  # pragma: no cover
    R, n = X.shape
    N = kinds.size
    U, Y, PH, O = (
        np.full((R, N), np.nan),
        np.full((R, N), np.nan),
        np.full((R, N), np.nan),
        np.full((R, N), np.nan),
    )  # noqa: E501
    o, u = np.zeros(N), np.zeros(N)
    phi = np.empty(N + consts.size)
    phi[N:] = consts
    xb, db = np.zeros(max(nx, 1))[:nx], np.zeros(max(nx, 1))[:nx]
    dX = np.zeros(n)
    for r in range(R):
        if (
            loop_rhs(
                fT,
                fS,
                fG,
                fR,
                fD,
                fphi,
                comp,
                t[r],
                X[r],
                dX,
                nx,
                kinds,
                ns,
                offs,
                P,
                ovr,
                uvr,
                umax,
                o,
                u,
                phi,
                xb,
                db,
            )
            == 0
        ):  # noqa: E501
            U[r], PH[r], O[r] = u, phi[:N], o
            Y[r] = phi[:N] * o
    return U, Y, PH, O
