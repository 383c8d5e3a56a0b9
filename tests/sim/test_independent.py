"""Whole-loop cross-check for N = 3, n_i = 4, 5, 2 against a plain implementation.

The independent loop interprets the scenario's expression trees (``expr.evaluate``, not the
generated code) and calls the plain laws of ``_plain_laws`` (1-based dicts); it integrates
with ``solve_ivp`` directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _plain_laws import one_based, proposed, proposed_init
from scipy.integrate import solve_ivp

from resilient_dsc import load_scenario, simulate
from resilient_dsc.expr import evaluate

SCENARIO = Path(__file__).parents[1] / "data" / "smooth_n45.toml"
HORIZON = 0.4
# This loop is ill-conditioned in xhat_{2,.} (order 5): a 1e-12 change of x_{2,1}(0) moves
# xhat_{2,3} by ~1.5e-7 at t = 3 s, so agreement is asserted at 2e-6 absolute + 1e-6 relative.


def plain_loop(scenario):
    subs = scenario.subsystems
    orders = [s.model.n for s in subs]
    N = len(orders)
    xoff = np.concatenate([[0], np.cumsum(orders)]).astype(int)
    coff = xoff[-1] + np.concatenate([[0], np.cumsum([2 * n for n in orders])]).astype(int)

    def unpack(X, i):
        n = orders[i]
        c = X[coff[i] : coff[i] + 2 * n]
        return one_based(c[:n]), {j: c[n + j - 2] for j in range(2, n + 1)}, c[2 * n - 1]

    def rhs(t, X):
        dX = np.zeros_like(X)
        u = {}
        for i, s in enumerate(subs):
            g = s.controller
            xh, nubar, Pihat = unpack(X, i)
            y = evaluate(s.model.sensitivity, {"t": t}) * X[xoff[i]]
            kap = {j: g.kappa[j - 2] for j in range(2, g.n + 1)}
            ui, dxh, dnubar, dPi = proposed(
                g.D,
                one_based(g.b),
                one_based(g.alpha),
                kap,
                g.delta,
                g.rho,
                g.sigma,
                one_based(g.k),
                y,
                xh,
                nubar,
                Pihat,
            )
            u[i] = ui
            n = g.n
            dX[coff[i] : coff[i] + n] = [dxh[j] for j in range(1, n + 1)]
            dX[coff[i] + n : coff[i] + 2 * n - 1] = [dnubar[j] for j in range(2, n + 1)]
            dX[coff[i] + 2 * n - 1] = dPi
        for i, s in enumerate(subs):
            n = orders[i]
            env = {"t": t, f"u{i + 1}": u[i]}
            env.update({f"x{l + 1}_1": X[xoff[l]] for l in range(N)})
            env.update({f"x{i + 1}_{j}": X[xoff[i] + j - 1] for j in range(1, n + 1)})
            for j in range(1, n + 1):
                nxt = X[xoff[i] + j] if j < n else u[i]
                dX[xoff[i] + j - 1] = nxt + evaluate(s.model.psi[j - 1], env)
        return dX

    X0 = np.concatenate([np.asarray(s.model.x0) for s in subs] + [np.zeros(2 * n) for n in orders])
    for i, s in enumerate(subs):
        g = s.controller
        y0 = evaluate(s.model.sensitivity, {"t": 0.0}) * s.model.x0[0]
        nub = proposed_init(g.D, one_based(g.b), one_based(g.alpha), y0, one_based(g.xhat0), 0.0)
        X0[coff[i] + g.n : coff[i] + 2 * g.n - 1] = [nub[j] for j in range(2, g.n + 1)]
    return rhs, X0


@pytest.mark.slow  # ~15-40 s: the independent loop interprets the expression trees
def test_orders_4_5_2_against_plain_loop():
    s = load_scenario(SCENARIO)
    rhs, X0 = plain_loop(s)
    res = simulate(s, backend="reference", horizon=HORIZON)
    t_eval = res.t
    ref = solve_ivp(rhs, (0, HORIZON), X0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t_eval)
    assert ref.success
    names = [f"x{i}_{j}" for i, n in enumerate(s.orders, 1) for j in range(1, n + 1)]
    for i, n in enumerate(s.orders, 1):
        names += [f"xhat{i}_{j}" for j in range(1, n + 1)]
        names += [f"nubar{i}_{j}" for j in range(2, n + 1)] + [f"Pihat{i}"]
    for k, name in enumerate(names):
        np.testing.assert_allclose(res[name], ref.y[k], atol=2e-6, rtol=1e-6, err_msg=name)
    # and the comparison is not trivial: the states moved well away from their start
    assert max(np.abs(res[f"x{i}_1"] - res[f"x{i}_1"][0]).max() for i in (1, 2, 3)) > 0.05
