"""Multistep integrator of the compiled path: LSODA, Adams/BDF with switching (source text).

This file is *never imported*: :mod:`.modules` joins its text into the engine module last,
after the sources its prelude names (``_rhs_call``, ``_first_bad``, the Rosenbrock method's
``_lu_factor``/``_lu_solve``; the contract's status codes ``ST_*`` and carry slots ``C_*``,
``L_*``). It is a *stepper* (:mod:`.stepper`) of the one step loop ``_drive``
(``lsoda_carry`` is ``_drive`` with the functions at the end), which samples the grid, keeps
the counters and the carry and runs the budget and divergence checks for every integrator.

Method: a port of ODEPACK's LSODA (Hindmarsh 1983; Petzold, SIAM J. Sci. Stat. Comput. 4
(1983) 136-148) as SciPy runs it behind ``solve_ivp(method="LSODA")`` (its C translation
``scipy/integrate/src/lsoda.c``): scalar tolerances, ``jt = 2`` (full finite-difference
Jacobian, reused over steps; its columns coloured by the loop's structure, one call per
colour instead of ``n``, the same matrix bit for bit: :func:`_ms_prja`), ``itask = 5`` (one
step at a time, never past the horizon), no ``hmin``, ``hmax = max_step``. The state is the
Nordsieck array ``yh`` of ``h^j y^(j) / j!``; the nonstiff method is the variable-order
Adams family (orders 1..12, predictor-corrector with functional iteration), the stiff one
BDF (orders 1..5, chord Newton iteration with the dense LU of ``I - h el0 J``). Every 20
steps the step size each method could have taken is estimated (the Lipschitz estimate of the
Adams corrector against its stability region, the Jacobian norm for BDF) and the method
switched when the other one's step is at least ``ratio = 5`` times larger (BDF -> Adams: not
smaller). The error norm is LSODA's weighted max norm with ``ewt = rtol |y| + atol``
refreshed before every step.

Contracts of the engine: the grid is sampled with the Nordsieck interpolant (``intdy``,
k = 0) on the grid points of each step; the checks follow the reference path's order
(budget, sampling, divergence after every step); a non-finite derivative anywhere (stages,
Jacobian columns) ends the run as ``nonfinite`` at once, as the reference path's wrapper of
SciPy's LSODA does; LSODA's own failures are ``ST_ERRTEST`` (repeated error-test failures),
``ST_CONVERGENCE`` (repeated corrector failures) and ``ST_TOO_ACCURATE`` (tolerances below
machine precision); a step that no longer moves ``t`` is ``ST_SMALL_STEP``.

Carry (``new_carry_lsoda``): the driver's ``C`` with LSODA's scalars in slots ``L_*`` and
``F = [yh (13 n), P = I - h el0 J (n n, LU), pivots (n), ewt (n), savf (n), acor (n),
elco (12 x 13), tesco (12 x 3), el (13), cm1 (12), cm2 (5)]``, so a run split at stop times
(progress) takes exactly the steps of one call.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .carry_src import _new_carry
    from .contract import (
        L_CONIT,
        L_CRATE,
        L_EL0,
        L_H,
        L_HMXI,
        L_HOLD,
        L_HU,
        L_IALTH,
        L_ICOUNT,
        L_IPUP,
        L_IRFLAG,
        L_JSTART,
        L_L,
        L_LMAX,
        L_MAXORD,
        L_METH,
        L_MITER,
        L_MUSED,
        L_NJE,
        L_NQ,
        L_NQU,
        L_NSLP,
        L_NST,
        L_NSWITCH,
        L_PDEST,
        L_PDLAST,
        L_PDNORM,
        L_RC,
        L_RMAX,
        L_TN,
        L_TREP,
        L_TSW,
        LSODA_CARRY_SIZE,
        ST_CONVERGENCE,
        ST_ERRTEST,
        ST_NONFINITE,
        ST_OK,
        ST_SMALL_STEP,
        ST_TOO_ACCURATE,
    )
    from .head_src import LsodaLayout, LsodaWork, _inline, _jit, _jit_leaf, _twin, math, np
    from .loop_src import _drive, _first_bad, _stepper
    from .rhs_src import _rhs_call
    from .rosenbrock_src import _lu_factor, _lu_solve

UROUND = 2.220446049250313e-16
MS_CCMAX, MS_MAXCOR, MS_MSBP, MS_MXNCF, MS_RATIO = 0.3, 3, 20, 10, 5.0
MS_COLS = 13


@_jit
def _ms_layout(n):
    """Where the pieces of ``F`` start (see the module docstring) and its size: a
    :class:`~.contract.LsodaLayout`."""
    o_yh = 0
    o_p = o_yh + MS_COLS * n
    o_piv = o_p + n * n
    o_ewt = o_piv + n
    o_savf = o_ewt + n
    o_acor = o_savf + n
    o_elco = o_acor + n
    o_tesco = o_elco + 12 * 13
    o_el = o_tesco + 12 * 3
    o_cm1 = o_el + 13
    o_cm2 = o_cm1 + 12
    size = o_cm2 + 5
    return LsodaLayout(
        o_yh, o_p, o_piv, o_ewt, o_savf, o_acor, o_elco, o_tesco, o_el, o_cm1, o_cm2, size
    )


@_jit
def new_carry_lsoda(X0, S, tab):
    """Carry ``(C, Y, F)`` of an LSODA run of the system ``S`` from the full closed-loop state
    ``X0``: ``F`` = [LSODA's arrays (:func:`_ms_layout`) | its scratch | the loop's]."""
    n = X0.size
    return _new_carry(X0, S, LSODA_CARRY_SIZE, _ms_layout(n).size + _lsoda_scratch_size(n))


@_inline
def _lsoda_scratch_size(n):
    """The pivots as integers (n), the corrector's iterate (n), a bad derivative (3), prja's
    point (n) and cfode's scratch (13)."""
    return 3 * n + 16


@_jit_leaf
def _ms_vmnorm(v, w):
    """LSODA's weighted max norm ``max_i |v_i| w_i`` (``w``: inverse error weights)."""
    vm = 0.0
    for i in range(v.size):
        a = abs(v[i]) * w[i]
        if a > vm:
            vm = a
    return vm


@_jit_leaf
def _ms_cfode(meth, elco, tesco, pc):
    """Coefficients ``el`` (``elco[nq - 1]``) and test constants (``tesco[nq - 1]``) of the
    Adams (``meth = 1``, orders 1..12) or BDF (``meth = 2``, orders 1..5) family in the
    Nordsieck form (ODEPACK's ``cfode``); ``pc`` (13) is its scratch."""
    for i in range(13):
        pc[i] = 0.0
    if meth == 1:
        elco[0, 0] = 1.0
        elco[0, 1] = 1.0
        tesco[0, 0] = 0.0
        tesco[0, 1] = 2.0
        tesco[1, 0] = 1.0
        tesco[11, 2] = 0.0
        pc[0] = 1.0
        rqfac = 1.0
        for nq in range(1, 12):
            rq1fac = rqfac
            rqfac = rqfac / (nq + 1)
            pc[nq] = 0.0
            for ib in range(nq):
                pc[nq - ib] = pc[nq - ib - 1] + nq * pc[nq - ib]
            pc[0] = nq * pc[0]
            pint = pc[0]
            xpin = pc[0] * 0.5
            tsign = 1.0
            for i in range(1, nq + 1):
                tsign = -tsign
                pint = pint + tsign * pc[i] / (i + 1)
                xpin = xpin + tsign * pc[i] / (i + 2)
            elco[nq, 0] = pint * rq1fac
            elco[nq, 1] = 1.0
            for i in range(1, nq + 1):
                elco[nq, i + 1] = rq1fac * pc[i] / (i + 1)
            agamq = rqfac * xpin
            ragq = 1.0 / agamq
            tesco[nq, 1] = ragq
            if nq < 11:
                tesco[nq + 1, 0] = ragq * rqfac / (nq + 2)
            tesco[nq - 1, 2] = ragq
        return
    pc[0] = 1.0
    rq1fac = 1.0
    for nq in range(5):
        pc[nq + 1] = 0.0
        for ib in range(nq + 1):
            pc[nq - ib + 1] = pc[nq - ib] + (nq + 1) * pc[nq - ib + 1]
        pc[0] = (nq + 1) * pc[0]
        for i in range(nq + 2):
            elco[nq, i] = pc[i] / pc[1]
        elco[nq, 1] = 1.0
        tesco[nq, 0] = rq1fac
        tesco[nq, 1] = (nq + 2) / elco[nq, 0]
        tesco[nq, 2] = (nq + 3) / elco[nq, 0]
        rq1fac = rq1fac / (nq + 1)


@_jit_leaf
def _ms_reset(C, elco, el):
    """``el`` of the current order and the constants that follow it (``stoda`` label 150)."""
    nq = int(C[L_NQ])
    for i in range(int(C[L_L])):
        el[i] = elco[nq - 1, i]
    C[L_RC] = C[L_RC] * el[0] / C[L_EL0]
    C[L_EL0] = el[0]
    C[L_CONIT] = 0.5 / (nq + 2)


@_jit_leaf
def _ms_rescale(C, rh, yh, sm1):
    """New step ``h rh`` (bounded by ``rmax``, ``hmax`` and, for Adams, the stability
    region): rescale the Nordsieck columns (``stoda`` labels 175-180)."""
    h = C[L_H]
    rh = min(rh, C[L_RMAX])
    rh = rh / max(1.0, abs(h) * C[L_HMXI] * rh)
    nq = int(C[L_NQ])
    if C[L_METH] != 2.0:
        C[L_IRFLAG] = 0.0
        pdh = max(abs(h) * C[L_PDLAST], 0.000001)
        if rh * pdh * 1.00001 >= sm1[nq - 1]:
            rh = sm1[nq - 1] / pdh
            C[L_IRFLAG] = 1.0
    r = 1.0
    n = yh.shape[1]
    for j in range(1, int(C[L_L])):
        r = r * rh
        for i in range(n):
            yh[j, i] = yh[j, i] * r
    C[L_H] = h * rh
    C[L_RC] = C[L_RC] * rh
    C[L_IALTH] = C[L_L]


@_jit_leaf
def _ms_predict(C, yh):
    """Advance ``tn`` by ``h`` and predict: ``yh`` times the Pascal triangle matrix."""
    if abs(C[L_RC] - 1.0) > MS_CCMAX:
        C[L_IPUP] = C[L_MITER]
    if C[L_NST] >= C[L_NSLP] + MS_MSBP:
        C[L_IPUP] = C[L_MITER]
    C[L_TN] = C[L_TN] + C[L_H]
    nq = int(C[L_NQ])
    n = yh.shape[1]
    for j in range(nq - 1, -1, -1):
        for k in range(j, nq):
            for i in range(n):
                yh[k, i] = yh[k, i] + yh[k + 1, i]


@_jit_leaf
def _ms_retract(C, yh, told):
    """Undo :func:`_ms_predict` after a failed attempt (``stoda`` labels 430-445, 500-515)."""
    C[L_TN] = told
    nq = int(C[L_NQ])
    n = yh.shape[1]
    for j in range(nq - 1, -1, -1):
        for k in range(j, nq):
            for i in range(n):
                yh[k, i] = yh[k, i] - yh[k + 1, i]


@_jit_leaf
def _ms_interp(t, C, yh, out):
    """The Nordsieck interpolant at ``t`` (``intdy`` with k = 0)."""
    nq = int(C[L_NQ])
    s = (t - C[L_TN]) / C[L_H]
    n = yh.shape[1]
    for i in range(n):
        out[i] = yh[nq, i]
    for jb in range(1, nq + 1):
        for i in range(n):
            out[i] = yh[nq - jb, i] + s * out[i]


@_jit_leaf
def _ms_prja(C, y, y0, ewt, ftem, savf, P, piv, S, u, phi, bad):
    """``P = I - h el0 J`` with ``J`` by forward differences at the predicted ``y`` (LSODA's
    increments; ``y0`` holds the unperturbed point), its norm into ``C[L_PDNORM]`` and its LU;
    returns ``(RHS calls, singular)``.

    Coloured (``S.jac_*``, see :mod:`.sparsity`): the columns of one colour reach no common
    row, so they are perturbed together, each by its own increment, one call per colour;
    column ``j`` takes its pattern's rows and, elsewhere, the ``0 * fac`` the column-by-column
    difference gives there. Every row sees the inputs of its column's own call, so ``P`` is
    that of ``n`` one-column calls bit for bit. A non-finite column ends with ``bad = [index,
    time, value]``: the entry the column-by-column difference reports (the first non-finite
    row of the lowest non-finite column; colours holding a lower column are still tried)."""
    n = y.size
    C[L_NJE] += 1.0
    tn = C[L_TN]
    hl0 = C[L_H] * C[L_EL0]
    fac = _ms_vmnorm(savf, ewt)
    r0 = 1000.0 * abs(C[L_H]) * UROUND * n * fac
    if r0 == 0.0:
        r0 = 1.0
    srur = math.sqrt(UROUND)
    cptr = S.jac_colour_ptr
    ccol = S.jac_colour_cols
    rptr = S.jac_col_ptr
    rows = S.jac_col_rows
    for i in range(n):
        y0[i] = y[i]
    calls = 0
    bad_col = n  # the lowest non-finite column so far (n: none)
    for c in range(cptr.size - 1):
        if ccol[cptr[c]] >= bad_col:
            continue  # columns ascending: none here could be reported
        for q in range(cptr[c], cptr[c + 1]):
            j = ccol[q]
            y[j] = y[j] + max(srur * abs(y0[j]), r0 / ewt[j])
        _rhs_call(tn, y, ftem, S, u, phi)
        calls += 1
        for q in range(cptr[c], cptr[c + 1]):
            y[ccol[q]] = y0[ccol[q]]
        k = _first_bad(ftem)
        if k >= 0:
            for q in range(cptr[c], cptr[c + 1]):
                j = ccol[q]
                for p in range(rptr[j], rptr[j + 1]):
                    i = rows[p]
                    if j < bad_col and not math.isfinite(ftem[i]):
                        bad_col = j
                        bad[0], bad[1], bad[2] = i, tn, ftem[i]
            if ccol[cptr[c]] < bad_col:  # outside every pattern (cannot be): still report
                bad_col = ccol[cptr[c]]
                bad[0], bad[1], bad[2] = k, tn, ftem[k]
            continue
        for q in range(cptr[c], cptr[c + 1]):
            j = ccol[q]
            fac = -hl0 / max(srur * abs(y0[j]), r0 / ewt[j])
            zero = 0.0 * fac  # (f_i - f_i) * fac: a row the column does not reach
            for i in range(n):
                P[i, j] = zero
            for p in range(rptr[j], rptr[j + 1]):
                i = rows[p]
                P[i, j] = (ftem[i] - savf[i]) * fac
    if bad_col < n:
        return calls, False
    an = 0.0  # fnorm: the matrix norm consistent with the weighted max norm
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += abs(P[i, j]) / ewt[j]
        an = max(an, acc * ewt[i])
    C[L_PDNORM] = an / abs(hl0)
    for i in range(n):
        P[i, i] += 1.0
    return calls, not _lu_factor(P, piv)


@_jit_leaf
def _ms_stoda(C, W, sm1, S, u, phi):
    """One step of LSODA (ODEPACK's ``stoda`` as SciPy's C translation structures it) on the
    work ``W`` (:class:`~.contract.LsodaWork`; ``W.ys`` is stoda's ``y``).

    Returns ``(kflag, RHS calls, rejected attempts)``: kflag 0 success, -1 repeated error
    test failures, -2 repeated corrector failures, -9 a non-finite derivative (``W.bad``).
    """
    yh, y, ewt, savf, acor, P, piv = W.yh, W.ys, W.ewt, W.savf, W.acor, W.P, W.piv
    elco, tesco, el, cm1, cm2, bad, pc = W.elco, W.tesco, W.el, W.cm1, W.cm2, W.bad, W.pc
    n = y.size
    mxords = 5
    mxordn = 12
    calls = 0
    rejected = 0
    kflag = 0
    told = C[L_TN]
    ncf = 0
    jcur = 0
    rh = 0.0
    dsm = 0.0
    pdh = 0.0
    jstart = int(C[L_JSTART])
    if jstart == 0:
        C[L_LMAX] = C[L_MAXORD] + 1.0
        C[L_NQ] = 1.0
        C[L_L] = 2.0
        C[L_IALTH] = 2.0
        C[L_RMAX] = 10000.0
        C[L_RC] = 0.0
        C[L_EL0] = 1.0
        C[L_CRATE] = 0.7
        C[L_HOLD] = C[L_H]
        C[L_NSLP] = 0.0
        C[L_IPUP] = C[L_MITER]
        C[L_ICOUNT] = 20.0
        C[L_IRFLAG] = 0.0
        C[L_PDEST] = 0.0
        C[L_PDLAST] = 0.0
        _ms_cfode(np.int64(2), elco, tesco, pc)  # np.int64: one compile, not one per literal
        for i in range(5):
            cm2[i] = tesco[i, 1] * elco[i, i + 1]
        _ms_cfode(np.int64(1), elco, tesco, pc)
        for i in range(12):
            cm1[i] = tesco[i, 1] * elco[i, i + 1]
        _ms_reset(C, elco, el)
    elif jstart == -1:
        C[L_IPUP] = C[L_MITER]
        C[L_LMAX] = C[L_MAXORD] + 1.0
        if C[L_IALTH] == 1.0:
            C[L_IALTH] = 2.0
        if C[L_METH] != C[L_MUSED]:
            _ms_cfode(int(C[L_METH]), elco, tesco, pc)
            C[L_IALTH] = C[L_L]
            _ms_reset(C, elco, el)
        if C[L_H] != C[L_HOLD]:
            rh = C[L_H] / C[L_HOLD]
            C[L_H] = C[L_HOLD]
            _ms_rescale(C, rh, yh, sm1)
    elif jstart == -2:
        if C[L_H] != C[L_HOLD]:
            rh = C[L_H] / C[L_HOLD]
            C[L_H] = C[L_HOLD]
            _ms_rescale(C, rh, yh, sm1)
    _ms_predict(C, yh)
    pnorm = _ms_vmnorm(yh[0], ewt)
    reset_rmax = False
    while True:
        # ---- corrector (labels 220-410): 0 converged, 1 retry with a new J, 2 failed
        miter = int(C[L_MITER])
        meth = int(C[L_METH])
        nq = int(C[L_NQ])
        h = C[L_H]
        tn = C[L_TN]
        m = 0
        rate = 0.0
        dl = 0.0
        delp = 0.0
        for i in range(n):
            y[i] = yh[0, i]
        _rhs_call(tn, y, savf, S, u, phi)
        calls += 1
        k = _first_bad(savf)
        if k >= 0:
            bad[0], bad[1], bad[2] = k, tn, savf[k]
            return -9, calls, rejected
        cstat = 0
        if C[L_IPUP] > 0.0:
            c2, singular = _ms_prja(C, y, W.y0, ewt, acor, savf, P, piv, S, u, phi, bad)
            calls += c2
            if bad[0] >= 0:
                return -9, calls, rejected
            jcur = 1
            C[L_IPUP] = 0.0
            C[L_RC] = 1.0
            C[L_NSLP] = C[L_NST]
            C[L_CRATE] = 0.7
            if singular:
                cstat = 2
        if cstat == 0:
            for i in range(n):
                acor[i] = 0.0
            el0 = el[0]
            tq2 = tesco[nq - 1, 1]
            while True:
                if miter == 0:
                    for i in range(n):
                        savf[i] = h * savf[i] - yh[1, i]
                        y[i] = savf[i] - acor[i]
                    dl = _ms_vmnorm(y, ewt)
                    for i in range(n):
                        y[i] = yh[0, i] + el0 * savf[i]
                        acor[i] = savf[i]
                else:
                    for i in range(n):
                        y[i] = h * savf[i] - (yh[1, i] + acor[i])
                    _lu_solve(P, piv, y)
                    dl = _ms_vmnorm(y, ewt)
                    for i in range(n):
                        acor[i] = acor[i] + y[i]
                        y[i] = yh[0, i] + el0 * acor[i]
                if dl <= 100.0 * pnorm * UROUND:
                    break
                if m != 0 or meth != 1:
                    if m != 0:
                        rm = 1024.0
                        if dl <= 1024.0 * delp:
                            rm = dl / delp
                        rate = max(rate, rm)
                        C[L_CRATE] = max(0.2 * C[L_CRATE], rm)
                    dcon = dl * min(1.0, 1.5 * C[L_CRATE]) / (tq2 * C[L_CONIT])
                    if dcon <= 1.0:
                        C[L_PDEST] = max(C[L_PDEST], rate / abs(h * el0))
                        if C[L_PDEST] != 0.0:
                            C[L_PDLAST] = C[L_PDEST]
                        break
                m += 1
                if m == MS_MAXCOR or (m >= 2 and dl > 2.0 * delp):
                    if miter != 0 and jcur != 1:
                        cstat = 1
                    else:
                        cstat = 2
                    break
                delp = dl
                _rhs_call(tn, y, savf, S, u, phi)
                calls += 1
                k = _first_bad(savf)
                if k >= 0:
                    bad[0], bad[1], bad[2] = k, tn, savf[k]
                    return -9, calls, rejected
        if cstat == 1:  # retry at the same point with a fresh Jacobian
            C[L_IPUP] = C[L_MITER]
            continue
        if cstat == 2:  # corrector failure (label 430): shrink h by 4 and predict again
            rejected += 1
            ncf += 1
            C[L_RMAX] = 2.0
            _ms_retract(C, yh, told)
            if ncf == MS_MXNCF:
                kflag = -2
                break
            C[L_IPUP] = C[L_MITER]
            _ms_rescale(C, 0.25, yh, sm1)
            _ms_predict(C, yh)
            pnorm = _ms_vmnorm(yh[0], ewt)
            continue
        jcur = 0
        # ---- local error test (label 450)
        if m == 0:
            dsm = dl / tesco[nq - 1, 1]
        else:
            dsm = _ms_vmnorm(acor, ewt) / tesco[nq - 1, 1]
        rhup = 0.0
        if dsm > 1.0:  # error test failed (label 500)
            rejected += 1
            kflag -= 1
            _ms_retract(C, yh, told)
            C[L_RMAX] = 2.0
            if kflag <= -3:  # label 640: restart at order 1 from a fresh derivative
                if kflag == -10:
                    kflag = -1
                    break
                C[L_H] = C[L_H] * 0.1
                for i in range(n):
                    y[i] = yh[0, i]
                _rhs_call(C[L_TN], y, savf, S, u, phi)
                calls += 1
                k = _first_bad(savf)
                if k >= 0:
                    bad[0], bad[1], bad[2] = k, C[L_TN], savf[k]
                    return -9, calls, rejected
                for i in range(n):
                    yh[1, i] = C[L_H] * savf[i]
                C[L_IPUP] = C[L_MITER]
                C[L_IALTH] = 5.0
                if nq != 1:
                    C[L_NQ] = 1.0
                    C[L_L] = 2.0
                    _ms_reset(C, elco, el)
                _ms_predict(C, yh)
                pnorm = _ms_vmnorm(yh[0], ewt)
                continue
        else:  # success: update yh, maybe switch methods, choose h and order
            kflag = 0
            reset_rmax = True
            C[L_NST] += 1.0
            C[L_HU] = h
            C[L_NQU] = nq
            C[L_MUSED] = meth
            l = int(C[L_L])
            for j in range(l):
                ej = el[j]
                for i in range(n):
                    yh[j, i] = yh[j, i] + ej * acor[i]
            C[L_ICOUNT] -= 1.0
            switched = False
            if C[L_ICOUNT] < 0.0 and meth == 1:  # Adams: would BDF take a longer step?
                clean = dsm > 100.0 * pnorm * UROUND and C[L_PDEST] != 0.0
                if not (nq > 5 or (not clean and C[L_IRFLAG] == 0.0)):
                    rh1 = 0.0
                    rh2 = 0.0
                    nqm2 = nq
                    if not clean:
                        rh2 = 2.0
                        nqm2 = min(nq, mxords)
                    else:
                        exsm = 1.0 / l
                        rh1 = 1.0 / (1.2 * dsm**exsm + 0.0000012)
                        rh1it = 2.0 * rh1
                        pdh = C[L_PDLAST] * abs(h)
                        if pdh * rh1 > 0.00001:
                            rh1it = sm1[nq - 1] / pdh
                        rh1 = min(rh1, rh1it)
                        if nq > mxords:
                            nqm2 = mxords
                            lm2 = mxords + 1
                            exm2 = 1.0 / lm2
                            dm2 = _ms_vmnorm(yh[lm2], ewt) / cm2[mxords - 1]
                            rh2 = 1.0 / (1.2 * dm2**exm2 + 0.0000012)
                        else:
                            dm2 = dsm * (cm1[nq - 1] / cm2[nq - 1])
                            rh2 = 1.0 / (1.2 * dm2**exsm + 0.0000012)
                            nqm2 = nq
                    if not clean or rh2 >= MS_RATIO * rh1:
                        rh = rh2
                        C[L_ICOUNT] = 20.0
                        C[L_METH] = 2.0
                        C[L_MITER] = 2.0  # jt = 2: finite-difference full Jacobian
                        C[L_PDLAST] = 0.0
                        C[L_NQ] = nqm2
                        C[L_L] = nqm2 + 1
                        switched = True
            elif C[L_ICOUNT] < 0.0:  # BDF: would Adams take a step at least as long?
                exsm = 1.0 / l
                if mxordn >= nq:
                    dm1 = dsm * (cm2[nq - 1] / cm1[nq - 1])
                    rh1 = 1.0 / (1.2 * dm1**exsm + 0.0000012)
                    nqm1 = nq
                    exm1 = exsm
                else:
                    nqm1 = mxordn
                    lm1 = mxordn + 1
                    exm1 = 1.0 / lm1
                    dm1 = _ms_vmnorm(yh[lm1], ewt) / cm1[mxordn - 1]
                    rh1 = 1.0 / (1.2 * dm1**exm1 + 0.0000012)
                rh1it = 2.0 * rh1
                pdh = C[L_PDNORM] * abs(h)
                if pdh * rh1 > 0.00001:
                    rh1it = sm1[nqm1 - 1] / pdh
                rh1 = min(rh1, rh1it)
                rh2 = 1.0 / (1.2 * dsm**exsm + 0.0000012)
                if rh1 * MS_RATIO >= 5.0 * rh2:
                    dm1 = max(0.001, rh1) ** exm1 * dm1
                    if dm1 > 1000.0 * UROUND * pnorm:
                        rh = rh1
                        C[L_ICOUNT] = 20.0
                        C[L_METH] = 1.0
                        C[L_MITER] = 0.0
                        C[L_PDLAST] = 0.0
                        C[L_NQ] = nqm1
                        C[L_L] = nqm1 + 1
                        switched = True
            if switched:
                C[L_NSWITCH] += 1.0
                _ms_rescale(C, rh, yh, sm1)
                break
            C[L_IALTH] -= 1.0
            if C[L_IALTH] == 0.0:
                lmax = int(C[L_LMAX])
                if l != lmax:
                    for i in range(n):
                        savf[i] = acor[i] - yh[lmax - 1, i]
                    dup = _ms_vmnorm(savf, ewt) / tesco[nq - 1, 2]
                    exup = 1.0 / (l + 1.0)
                    rhup = 1.0 / (1.4 * dup**exup + 0.0000014)
            else:
                lmax = int(C[L_LMAX])
                if not (C[L_IALTH] > 1.0 or l == lmax):
                    for i in range(n):
                        yh[lmax - 1, i] = acor[i]
                reset_rmax = False
                break
        # ---- step size and order for the next step or the retry (labels 540-630)
        l = int(C[L_L])
        lmax = int(C[L_LMAX])
        exsm = 1.0 / l
        rhsm = 1.0 / (1.2 * dsm**exsm + 0.0000012)
        rhdn = 0.0
        if nq != 1:
            ddn = _ms_vmnorm(yh[l - 1], ewt) / tesco[nq - 1, 0]
            exdn = 1.0 / nq
            rhdn = 1.0 / (1.3 * ddn**exdn + 0.0000013)
        if meth == 1:
            pdh = max(abs(h) * C[L_PDLAST], 0.000001)
            if l < lmax:
                rhup = min(rhup, sm1[l - 1] / pdh)
            rhsm = min(rhsm, sm1[nq - 1] / pdh)
            if nq > 1:
                rhdn = min(rhdn, sm1[nq - 2] / pdh)
            C[L_PDEST] = 0.0
        if rhsm >= rhup:
            if rhsm >= rhdn:
                newq = nq
                rh = rhsm
            else:
                newq = nq - 1
                rh = rhdn
                if kflag < 0 and rh > 1.0:
                    rh = 1.0
        elif rhup > rhdn:
            newq = l
            rh = rhup
            if rh < 1.1:
                C[L_IALTH] = 3.0
                reset_rmax = False
                break
            r = el[l - 1] / l
            for i in range(n):
                yh[newq, i] = acor[i] * r
            C[L_NQ] = newq
            C[L_L] = newq + 1
            _ms_reset(C, elco, el)
            _ms_rescale(C, rh, yh, sm1)
            reset_rmax = True
            break
        else:
            newq = nq - 1
            rh = rhdn
            if kflag < 0 and rh > 1.0:
                rh = 1.0
        bypass = meth == 1 and rh * pdh * 1.00001 >= sm1[newq - 1]
        if not bypass and kflag == 0 and rh < 1.1:
            C[L_IALTH] = 3.0
            reset_rmax = False
            break
        if kflag <= -2:
            rh = min(rh, 0.2)
        if newq != nq:
            C[L_NQ] = newq
            C[L_L] = newq + 1
            _ms_reset(C, elco, el)
        _ms_rescale(C, rh, yh, sm1)
        if kflag == 0:
            reset_rmax = True
            break
        _ms_predict(C, yh)
        pnorm = _ms_vmnorm(yh[0], ewt)
    if kflag == 0:
        if reset_rmax:
            C[L_RMAX] = 10.0
        r = 1.0 / tesco[int(C[L_NQU]) - 1, 1]
        for i in range(n):
            acor[i] = acor[i] * r
    C[L_HOLD] = C[L_H]
    C[L_JSTART] = 1.0
    return kflag, calls, rejected


# LSODA as a stepper of the one step loop ``_drive`` (loop_src). ``tab``: a
# :class:`~.contract.MultistepTableau`, the Adams stability bounds of orders 1..12
# (:mod:`.multistep`); ``F`` holds the Nordsieck array and the rest of LSODA's arrays (module
# docstring); the horizon is LSODA's ``tcrit`` (itask = 5).


@_inline
def _lsoda_work(S, n, F, tab):
    """Views of LSODA's arrays in the carry ``F``, the pivots and the corrector's scratch (all
    in ``F``)."""
    L = _ms_layout(n)
    pivf = F[L.piv : L.ewt]
    o = L.size  # the scratch after LSODA's arrays (new_carry_lsoda sizes it)
    piv = F[o : o + n].view(np.int64)
    for i in range(n):
        piv[i] = int(pivf[i])
    return LsodaWork(
        F[L.yh : L.P].reshape((MS_COLS, n)),
        F[L.P : L.piv].reshape((n, n)),
        pivf,
        piv,
        F[L.ewt : L.savf],
        F[L.savf : L.acor],
        F[L.acor : L.elco],
        F[L.elco : L.tesco].reshape((12, 13)),
        F[L.tesco : L.el].reshape((12, 3)),
        F[L.el : L.cm1],
        F[L.cm1 : L.cm2],
        F[L.cm2 : L.size],
        F[o + n : o + 2 * n],  # the corrector's iterate (stoda's y)
        F[o + 2 * n : o + 2 * n + 3],  # a non-finite derivative: index, time, value
        F[o + 2 * n + 3 : o + 3 * n + 3],  # the difference Jacobian's unperturbed point (prja)
        F[o + 3 * n + 3 : o + 3 * n + 16],  # cfode's scratch
    )


@_inline
def _lsoda_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab):
    """LSODA's start (``lsoda`` block c): order 1 Adams, the initial derivative, first step."""
    yh, ewt = W.yh, W.ewt
    n = y.size
    calls = 0
    status, fidx, ftime, fval = ST_OK, -1, math.nan, math.nan
    C[L_TN] = t
    C[L_TSW] = t
    C[L_METH] = 1.0
    C[L_MITER] = 0.0
    C[L_MAXORD] = 12.0
    C[L_NQ] = 1.0
    C[L_H] = 1.0
    C[L_JSTART] = 0.0
    C[L_HMXI] = 1.0 / max_step if math.isfinite(max_step) else 0.0
    for i in range(n):
        yh[0, i] = y[i]
    if t_end > t:
        _rhs_call(t, y, yh[1], S, u, phi)
        calls += 1
        k = _first_bad(yh[1])
        if k >= 0:
            status, fidx, ftime, fval = ST_NONFINITE, k, t, yh[1, k]
        for i in range(n):
            ewt[i] = 1.0 / (rtol * abs(y[i]) + atol)
        tdist = abs(t_end - t)
        w0 = max(abs(t), abs(t_end))
        if status == ST_OK and tdist < 2.0 * UROUND * w0:
            status, ftime = ST_SMALL_STEP, t
        tol = min(max(rtol, 100.0 * UROUND), 0.001)
        sm = _ms_vmnorm(yh[1], ewt)
        sm = 1.0 / (tol * w0 * w0) + tol * sm * sm
        h0 = min(1.0 / math.sqrt(sm), tdist)
        rh = abs(h0) * C[L_HMXI]
        if rh > 1.0:
            h0 = h0 / rh
        C[L_H] = h0
        for i in range(n):
            yh[1, i] = h0 * yh[1, i]
    return abs(C[L_H]), calls, status, fidx, ftime, fval


@_inline
def _lsoda_step(
    t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi, rtol, atol, max_step, tab
):
    """One LSODA step (``lsoda`` blocks d, e and ``stoda``), never past the horizon."""
    yh = W.yh
    ewt = W.ewt
    bad = W.bad
    n = y.size
    tcrit = t_end
    status, fidx, ftime, fval = ST_OK, -1, math.nan, math.nan
    if C[L_NST] > 0.0:  # itask = 5: never step past the horizon (block d)
        tn = C[L_TN]
        h = C[L_H]
        tnext = tn + h * (1.0 + 4.0 * UROUND)
        if (tnext - tcrit) * h > 0.0:
            C[L_H] = (tcrit - tn) * (1.0 - 4.0 * UROUND)
            if C[L_JSTART] >= 0.0:
                C[L_JSTART] = -2.0
    for i in range(n):  # error weights from the current state (block e)
        ewt[i] = 1.0 / (rtol * abs(yh[0, i]) + atol)
    if UROUND * _ms_vmnorm(yh[0], ewt) > 0.01:
        return t, abs(C[L_H]), 0, 0, ST_TOO_ACCURATE, fidx, t, fval
    if C[L_TN] + C[L_H] == C[L_TN]:
        return t, abs(C[L_H]), 0, 0, ST_SMALL_STEP, fidx, t, fval
    bad[0] = -1.0
    kflag, calls, rej = _ms_stoda(C, W, tab.sm1, S, u, phi)
    if kflag == -9:  # ``y`` is still the state at ``t``
        status, fidx, ftime, fval = ST_NONFINITE, int(bad[0]), bad[1], bad[2]
        return t, abs(C[L_H]), calls, rej, status, fidx, ftime, fval
    if kflag < 0:
        status = ST_ERRTEST if kflag == -1 else ST_CONVERGENCE
        for i in range(n):
            y[i] = yh[0, i]
        return t, abs(C[L_H]), calls, rej, status, fidx, C[L_TN], fval
    if C[L_METH] != C[L_MUSED]:  # a switch was made: complete it on the next step
        C[L_TSW] = C[L_TN]
        C[L_MAXORD] = 5.0 if C[L_METH] == 2.0 else 12.0
        C[L_JSTART] = -1.0
    tn = C[L_TN]
    hit = abs(tn - tcrit) <= 100.0 * UROUND * (abs(tn) + abs(C[L_H]))
    for i in range(n):
        ynew[i] = yh[0, i]
    return tcrit if hit else tn, abs(C[L_H]), calls, rej, status, fidx, ftime, fval


@_inline
def _lsoda_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab):
    """Nothing: the Nordsieck array is the dense output."""
    return 0


@_inline
def _lsoda_dense(tg, t, t_new, y, ynew, out, C, F, W, tab):
    """The Nordsieck interpolant at ``tg`` (``intdy``, k = 0)."""
    _ms_interp(tg, C, W.yh, out)


@_inline
def _lsoda_accepted(y, C, F, W, tab):
    """Nothing: ``stoda`` has updated the Nordsieck array."""
    return


@_inline
def _lsoda_finish(t, C, F, W, tab):
    """The pivots back into ``F`` and the time reached."""
    pivf, piv = W.pivf, W.piv
    for i in range(piv.size):
        pivf[i] = piv[i]
    C[L_TREP] = t


#: the LSODA stepper of ``_drive``
LSODA_STEPPER = _stepper("lsoda")

lsoda_carry = _twin(_drive, "lsoda_carry", _jit_leaf, **LSODA_STEPPER)
