"""C99 code for one subsystem's sampled-data controller (deployment).

The generated ``controller_<i>.c`` is a line-by-line transcription of
:mod:`resilient_dsc.control.laws` (``dsc_init``/``dsc_rhs`` with ``tanh2_over_z`` and
``H_term``, or ``domination_init``/``domination_rhs``) and of the RK4 period update of
:func:`resilient_dsc.realloop.sampled.rk4_step`, with the same operation order, so that it
reproduces the Python ``SampledController.step`` to rounding (the test compiles it and checks
1e-12). It is a second implementation by necessity (C has no Python); the test is the guard.
The gains and ``Ts`` are baked in as constants; the only header used is ``<math.h>``
(``tanh``, ``fabs``): link with ``-lm``.

API (``i`` = subsystem number)::

    typedef struct { double s[CONTROLLER_i_NSTATE]; } controller_i_state;
    void   controller_i_init(controller_i_state *st, double y0);   /* method §3 init */
    double controller_i_step(controller_i_state *st, double t, double y);  /* u_k; advances Ts */

The law itself is emitted by :func:`law_code` as C functions of a gains struct (``{p}gains``,
``{p}init``, ``{p}rhs``, ``{p}sample`` for a symbol prefix ``p``), so the FMU export
(:mod:`resilient_dsc.fmi`) compiles the very same text with the gains as run-time
parameters instead of constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control.gains import DominationGains, Gains, ProposedGains
from ..control.laws import SMALL_W


def _c(v: float) -> str:
    """A double literal that round-trips exactly (``repr`` gives the shortest such digits)."""
    if not math.isfinite(v):
        raise ValueError(f"cannot bake the non-finite constant {v} into C")
    text = repr(float(v))
    return text if any(ch in text for ch in ".eE") else text + ".0"


def _array(values) -> str:
    return "{" + ", ".join(_c(v) for v in values) + "}"


@dataclass(frozen=True)
class CController:
    """The generated pair of files for subsystem ``i``."""

    i: int
    header: str  #: controller_<i>.h
    source: str  #: controller_<i>.c

    @property
    def names(self) -> tuple[str, str]:
        return f"controller_{self.i}.h", f"controller_{self.i}.c"


@dataclass(frozen=True)
class LawCode:
    """One subsystem's law as C: a gains struct and functions of it (prefix ``p``).

    ``fields`` lists the struct members in declaration order as ``(name, values)``; a member
    with one value is a scalar, otherwise an array of ``len(values)``. ``values`` are the
    gains' numbers (the initializer of :meth:`initializer`).
    """

    kind: str  #: "proposed", "nonadaptive" or "domination"
    prefix: str  #: C symbol prefix of the struct and functions
    n: int  #: subsystem order n_i
    n_states: int  #: controller state length
    fields: tuple[tuple[str, tuple[float, ...]], ...]
    scalar: frozenset[str]  #: names of the scalar members
    typedef: str  #: ``typedef struct {...} {p}gains;``
    functions: str  #: ``{p}init``, ``{p}rhs``, ``{p}sample`` (static)
    laws: str  #: which functions of control/laws.py it mirrors
    layout: str  #: what each state entry is

    def initializer(self) -> str:
        """C initializer ``{...}`` of the struct with the gains' values."""
        parts = [_c(v[0]) if name in self.scalar else _array(v) for name, v in self.fields]
        return "{" + ", ".join(parts) + "}"


#: shared helper of every proposed law; emit once per C file (before the laws)
TANH2_OVER_Z = f"""\
/* (1/z) tanh^2(z/delta), smooth through z = 0 (35): laws.tanh2_over_z */
static double tanh2_over_z(double z, double delta)
{{
    const double small_w = {_c(SMALL_W)};
    double w = z / delta;
    double ratio;
    if (fabs(w) < small_w) {{
        double w2 = w * w;
        ratio = 1.0 - w2 / 3.0 + 2.0 * w2 * w2 / 15.0;
    }} else {{
        ratio = tanh(w) / w;
    }}
    return tanh(w) * ratio / delta;
}}
"""

_DSC_TYPE = """\
/* gains of subsystem {i}: observer (3), DSC (15)-(35), adaptation (26) */
typedef struct {{
    double D;               /* D_i of (3) */
    double b[{n}];          /* b_i,1..n of (3) */
    double alpha[{n}];      /* alpha_i,1..n of (25), (30), (35) */
    double kappa[{nk}];      /* kappa_i,2..n of (16), s */
    double delta;           /* delta_i of (35) */
    double rho;             /* rho_i of (26) (0: nonadaptive) */
    double sigma;           /* sigma_i of (26) */
    double kbar[{n}];       /* kbar_m = sum_(j=m..n) k_j, weights of H in (35) */
    double xh0[{n}];        /* xhat_i(0) */
    double pihat0;          /* Pihat_i(0) */
}} {p}gains;
"""

_DSC = """\
/* H_i(xh) = sum_(m=2..n) kbar_m xh_m^2 / D^(2m-2) (21), (35): laws.H_term */
static double {p}H_term(const {p}gains *g, const double *xh)
{{
    enum {{ N = {n} }};
    double total = 0.0;
    double d2 = g->D * g->D;
    double scale = 1.0;
    int m;
    for (m = 2; m <= N; ++m) {{
        double v;
        scale *= d2;
        v = xh[m - 1];
        total += g->kbar[m - 1] * v * v / scale;
    }}
    return total;
}}

/* laws.dsc_init: xh(0), Pihat(0), nubar_j(0) = nu_j(0) in order j = 2..n (docs/method.md §3) */
static void {p}init(const {p}gains *g, double y0, double *state)
{{
    enum {{ N = {n} }};
    double e, nu, Dp;
    int j, p;
    for (j = 0; j < N; ++j) {{
        state[j] = g->xh0[j];
    }}
    state[2 * N - 1] = g->pihat0;
    e = y0 - g->xh0[0];
    nu = -(g->alpha[0] + g->pihat0) * y0; /* nu_2 (25) */
    Dp = g->D;
    state[N] = nu;
    for (p = 2; p < N; ++p) {{ /* nu_(p+1) of (30) with (nu_p - nubar_p)/kappa_p = 0 */
        double zp;
        Dp *= g->D;
        zp = g->xh0[p - 1] - state[N + p - 2];
        nu = -g->alpha[p - 1] * zp - Dp * g->b[p - 1] * e;
        state[N + p - 1] = nu;
    }}
}}

/* laws.dsc_rhs: returns u of (35), writes d state/dt (observer (3), filters (16), (26)) */
static double {p}rhs(const {p}gains *g, double y, const double *state, double *dstate)
{{
    enum {{ N = {n} }};
    double pihat = state[2 * N - 1];
    double e = y - state[0];
    double nu = -(g->alpha[0] + pihat) * y; /* nu_2 (25) */
    double Dp = g->D;
    double Dn, nub, filt, zn, H, u, Dj;
    int p, j;
    for (p = 2; p < N; ++p) {{ /* filter of nu_p (16), then nu_(p+1) (30) */
        double zp;
        Dp *= g->D;
        nub = state[N + p - 2];
        filt = (nu - nub) / g->kappa[p - 2];
        dstate[N + p - 2] = filt;
        zp = state[p - 1] - nub;
        nu = -g->alpha[p - 1] * zp - Dp * g->b[p - 1] * e + filt;
    }}
    Dn = Dp * g->D;
    nub = state[2 * N - 2];
    filt = (nu - nub) / g->kappa[N - 2];
    dstate[2 * N - 2] = filt;
    zn = state[N - 1] - nub;
    H = {p}H_term(g, state);
    u = -g->alpha[N - 1] * zn - 2.0 * tanh2_over_z(zn, g->delta) * H - Dn * g->b[N - 1] * e
        + filt;
    Dj = 1.0;
    for (j = 0; j < N - 1; ++j) {{ /* observer (3) */
        Dj *= g->D;
        dstate[j] = state[j + 1] + Dj * g->b[j] * e;
    }}
    dstate[N - 1] = u + Dn * g->b[N - 1] * e;
    dstate[2 * N - 1] = g->rho * (y * y - g->sigma * pihat); /* (26), z_1 = y */
    return u;
}}
"""

_DOMINATION_TYPE = """\
/* gains of subsystem {i}: domination design of ref. [27] (docs/method.md §6) */
typedef struct {{
    double L;               /* scaling gain L_i */
    double a[{n}];          /* observer coefficients a_i,1..n */
    double c[{n}];          /* feedback coefficients c_i,1..n */
    double xh0[{n}];        /* xhat_i(0) */
}} {p}gains;
"""

_DOMINATION = """\
/* laws.domination_init */
static void {p}init(const {p}gains *g, double y0, double *state)
{{
    enum {{ N = {n} }};
    int j;
    (void)y0;
    for (j = 0; j < N; ++j) {{
        state[j] = g->xh0[j];
    }}
}}

/* laws.domination_rhs: u = -sum_j L^(n-j+1) c_j xh_j; observer with gains L^j a_j */
static double {p}rhs(const {p}gains *g, double y, const double *state, double *dstate)
{{
    enum {{ N = {n} }};
    double e = y - state[0];
    double u = 0.0;
    double Lp = 1.0;
    double Lj = 1.0;
    int j;
    for (j = N; j > 0; --j) {{ /* L^(n-j+1) for j = n..1 */
        Lp *= g->L;
        u -= Lp * g->c[j - 1] * state[j - 1];
    }}
    for (j = 0; j < N - 1; ++j) {{
        Lj *= g->L;
        dstate[j] = state[j + 1] + Lj * g->a[j] * e;
    }}
    dstate[N - 1] = u + Lj * g->L * g->a[N - 1] * e;
    return u;
}}
"""

_SAMPLE = """\
/* realloop.sampled.rk4_step: u from the current state s, then one RK4 step of length Ts of
 * d state/dt = F(state, y) with y held (the law's own right-hand side); s is updated. */
static double {p}sample(const {p}gains *g, double Ts, double y, double *s)
{{
    enum {{ NS = {ns} }};
    double k1[NS], k2[NS], k3[NS], k4[NS], s0[NS], s1[NS], s2[NS], s3[NS];
    double u, h2, h6;
    int j;
    for (j = 0; j < NS; ++j) {{
        s0[j] = s[j];
    }}
    u = {p}rhs(g, y, s0, k1);
    h2 = 0.5 * Ts;
    for (j = 0; j < NS; ++j) {{
        s1[j] = s0[j] + h2 * k1[j];
    }}
    {p}rhs(g, y, s1, k2);
    for (j = 0; j < NS; ++j) {{
        s2[j] = s0[j] + h2 * k2[j];
    }}
    {p}rhs(g, y, s2, k3);
    for (j = 0; j < NS; ++j) {{
        s3[j] = s0[j] + Ts * k3[j];
    }}
    {p}rhs(g, y, s3, k4);
    h6 = Ts / 6.0;
    for (j = 0; j < NS; ++j) {{
        s[j] = s0[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }}
    return u;
}}
"""


def law_code(gains: Gains, i: int, prefix: str = "", *, sample: bool = True) -> LawCode:
    """C of subsystem ``i``'s law for ``gains`` with C symbols prefixed by ``prefix``.

    Proposed laws call ``tanh2_over_z``: emit :data:`TANH2_OVER_Z` once before them.
    ``sample``: also emit ``{p}sample`` (the RK4 period update of the sampled-data loop).
    ``adaptive = False`` gives the ``nonadaptive`` law (rho = 0, Pihat = 0 as in
    :class:`~resilient_dsc.control.ProposedController`).
    """
    fmt = {"i": i, "p": prefix}
    if isinstance(gains, ProposedGains):
        g = gains
        n = g.n
        fields = (
            ("D", (g.D,)),
            ("b", g.b),
            ("alpha", g.alpha),
            ("kappa", g.kappa),
            ("delta", (g.delta,)),
            ("rho", (g.rho if g.adaptive else 0.0,)),
            ("sigma", (g.sigma,)),
            ("kbar", g.kbar),
            ("xh0", g.xhat0),
            ("pihat0", (g.Pihat0 if g.adaptive else 0.0,)),
        )
        scalar = frozenset({"D", "delta", "rho", "sigma", "pihat0"})
        typedef = _DSC_TYPE.format(n=n, nk=n - 1, **fmt)
        body = _DSC.format(n=n, **fmt)
        ns = 2 * n
        laws = "dsc_init, dsc_rhs, tanh2_over_z, H_term"
        layout = (
            f"s[0..{n - 1}] = xhat_{i},1..{n}; s[{n}..{2 * n - 2}] = nubar_{i},2..{n}; "
            f"s[{2 * n - 1}] = Pihat_{i}"
        )
    elif isinstance(gains, DominationGains):
        if gains.L is None:
            raise ValueError(
                "L: the domination gain L is not chosen; resolve it first "
                "(resilient_dsc.sim.choose_domination_L)"
            )
        n = gains.n
        fields = (("L", (gains.L,)), ("a", gains.a), ("c", gains.c), ("xh0", gains.xhat0))
        scalar = frozenset({"L"})
        typedef = _DOMINATION_TYPE.format(n=n, **fmt)
        body = _DOMINATION.format(n=n, **fmt)
        ns = n
        laws = "domination_init, domination_rhs"
        layout = f"s[0..{n - 1}] = xhat_{i},1..{n}"
    else:  # pragma: no cover - Gains is a closed union
        raise TypeError(f"no C template for {type(gains).__name__}")
    for _, values in fields:
        for v in values:
            _c(v)  # refuse a non-finite gain here, with the value named
    if sample:
        body += "\n" + _SAMPLE.format(ns=ns, **fmt)
    return LawCode(gains.kind, prefix, n, ns, fields, scalar, typedef, body, laws, layout)


_HEADER = """\
/* controller_{i}.h -- sampled-data local controller of subsystem {i} ({kind}).
 * Generated by resilient-dsc export-c from scenario '{scenario}'. Do not edit.
 * Sample period Ts = {ts} s; u is held (ZOH) for one period after each step. */
#ifndef CONTROLLER_{i}_H
#define CONTROLLER_{i}_H

#define CONTROLLER_{i}_NSTATE {ns}
#define CONTROLLER_{i}_SAMPLE_PERIOD {ts}

/* {layout} */
typedef struct {{
    double s[CONTROLLER_{i}_NSTATE];
}} controller_{i}_state;

/* Initialise the state from the first measurement y0 = y_{i}(0) (docs/method.md §3). */
void controller_{i}_init(controller_{i}_state *st, double y0);

/* One sample: returns u_k from the current state and y = y_{i}(t_k), then advances the
 * controller state over one period Ts by one RK4 step with y held. */
double controller_{i}_step(controller_{i}_state *st, double t, double y);

#endif /* CONTROLLER_{i}_H */
"""

_COMMON_HEAD = """\
/* controller_{i}.c -- sampled-data local controller of subsystem {i} ({kind}).
 * Generated by resilient-dsc export-c from scenario '{scenario}'. Do not edit.
 * Mirrors resilient_dsc/control/laws.py ({laws}) and
 * resilient_dsc/realloop/sampled.py (rk4_step) operation by operation. */
#include <math.h>

#include "controller_{i}.h"

static const double TS = {ts};
"""

_STEP = """\
static const law_gains GAINS = {init};

void controller_{i}_init(controller_{i}_state *st, double y0)
{{
    law_init(&GAINS, y0, st->s);
}}

/* u_k from the current state, then the state advances over one period TS (law_sample). */
double controller_{i}_step(controller_{i}_state *st, double t, double y)
{{
    (void)t; /* the laws are autonomous; t is part of the step(t, y) protocol */
    return law_sample(&GAINS, TS, y, st->s);
}}
"""


def generate_c(gains: Gains, i: int, Ts: float, scenario: str = "<python>") -> CController:
    """C99 header and source of subsystem ``i``'s sampled-data controller.

    Parameters
    ----------
    gains : ProposedGains or DominationGains
        Resolved gains (``DominationGains.L`` set; ``adaptive = False`` exports the
        ``nonadaptive`` law with rho = 0, Pihat = 0 as in :class:`ProposedController`).
    i : int
        1-based subsystem number (names the files and symbols).
    Ts : float
        Sample period, s, baked in.
    """
    if not (isinstance(i, int) and i >= 1):
        raise ValueError(f"subsystem: must be an integer >= 1, got {i!r}")
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"sample_period: must be > 0 s, got {Ts}")
    fmt = {"i": i, "scenario": scenario.replace("*/", "* /"), "ts": _c(Ts), "kind": gains.kind}
    law = law_code(gains, i, "law_")
    header = _HEADER.format(ns=law.n_states, layout=law.layout, **fmt)
    helper = TANH2_OVER_Z + "\n" if isinstance(gains, ProposedGains) else ""
    source = (
        _COMMON_HEAD.format(laws=law.laws, **fmt)
        + "\n"
        + law.typedef
        + "\n"
        + helper
        + law.functions
        + "\n"
        + _STEP.format(init=law.initializer(), **fmt)
    )
    return CController(i, header, source)
