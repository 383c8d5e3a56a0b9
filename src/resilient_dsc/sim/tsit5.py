"""Tsitouras 5(4) (``Tsit5``): an explicit Runge-Kutta pair as tableau data.

Ch. Tsitouras, "Runge-Kutta pairs of order 5(4) satisfying only the first column
simplifying assumption", Comput. Math. Appl. 62 (2011) 770-775. Seven stages, the last one
f at the new point (first same as last, as Dormand-Prince's RK45), a 5th-order solution
with an embedded 4th-order one for the step control, and a 4th-order continuous extension
``y(t + theta h) = y + h sum_i b_i(theta) k_i``.

:class:`Tsit5` is a subclass of SciPy's ``RungeKutta`` with SciPy's names (``C, A, B, E, P``):
the reference path runs it as it runs RK45, and the compiled engine's explicit-pair stepper
reads the same class (``sim/_fast/system.py``), so both backends integrate with one tableau.
The coefficients are the paper's, as published with 40 digits and rounded here to double
precision; ``tests/sim/test_tsit5.py`` checks the order conditions of both solutions (to
1e-15), the continuity of the dense output at theta = 1 and the convergence order.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate._ivp.rk import RungeKutta

#: the published coefficients as decimal strings (40 digits: the tests check the order
#: conditions on them in exact rational arithmetic), row by row
_C = ("0", "0.161", "0.327", "0.9", "0.9800255409045096857298102862870245954942", "1")
_A = (
    (),
    ("0.161",),
    ("-0.008480655492356988544426874250230774675121", "0.3354806554923569885444268742502307746751"),
    (
        "2.897153057105493432130432594192938764925",
        "-6.359448489975074843148159912383825625953",
        "4.362295432869581411017727318190886861028",
    ),
    (
        "5.325864828439256604428877920840511317836",
        "-11.74888356406282787774717033978577296189",
        "7.495539342889836208304604784564358155659",
        "-0.09249506636175524925650207933207191611350",
    ),
    (
        "5.861455442946420028659251486982647890394",
        "-12.92096931784710929170611868178335939542",
        "8.159367898576158643180400794539253485182",
        "-0.07158497328140099722453054252582973869127",
        "-0.02826905039406838290900305721271224146718",
    ),
)
_B = (
    "0.09646076681806522951816731316512876333712",
    "0.01",
    "0.4798896504144995747752495322905965199130",
    "1.379008574103741893192274821856872770756",
    "-3.290069515436080679901047585711363850115",
    "2.324710524099773982415355918398765796109",
)
_B_HAT = (
    "0.09468075576583945807478876255758922856118",
    "0.009183565540343253096776363936645313759814",
    "0.4877705284247615707855642599631228241517",
    "1.234297566930478985655109673884237654036",
    "-2.707712349983525454881109975059321670690",
    "1.866628418170587035753719399566211498666",
    "1/66",
)


def _number(text: str) -> float:
    num, _, den = text.partition("/")
    return float(num) / float(den) if den else float(num)


#: nodes c_1..c_6 (c_7 = 1 is the FSAL stage)
C = np.array([_number(v) for v in _C])
#: a_{ij} of stages 1..6, shape (6, 5) as SciPy's (stage 7 is the solution: its row is B)
A = np.zeros((6, 5))
for _i, _row in enumerate(_A):
    A[_i, : len(_row)] = [_number(v) for v in _row]
#: weights b_1..b_6 of the 5th-order solution (b_7 = 0)
B = np.array([_number(v) for v in _B])
#: weights bhat_1..bhat_7 of the embedded 4th-order solution
B_HAT = np.array([_number(v) for v in _B_HAT])

#: the error estimate's weights ``E = bhat - b`` over the 7 stages (SciPy's sign)
E = B_HAT - np.append(B, 0.0)

#: the continuous extension: ``b_i(theta) = sum_m P[i, m] theta^(m + 1)`` (SciPy's ``P``)
P = np.array(
    [
        [1.0, -2.763706197274826, 2.9132554618219126, -1.0530884977290216],
        [0.0, 0.13169999999999998, -0.2234, 0.1017],
        [0.0, 3.9302962368947516, -5.941033872131505, 2.490627285651253],
        [0.0, -12.411077166933676, 30.33818863028232, -16.548102889244902],
        [0.0, 37.50931341651104, -88.1789048947664, 47.37952196281928],
        [0.0, -27.896526289197286, 65.09189467479366, -34.87065786149661],
        [0.0, 1.5, -4.0, 2.5],
    ]
)


class Tsit5(RungeKutta):
    """Explicit Runge-Kutta method of order 5(4) of Tsitouras (2011), FSAL, with a
    4th-order dense output; the step size is controlled by the 4th-order estimate, as
    SciPy's RK45 (same arguments: ``fun, t0, y0, t_bound, max_step, rtol, atol``)."""

    order = 5
    error_estimator_order = 4
    n_stages = 6
    C = C
    A = A
    B = B
    E = E
    P = P


__all__ = ["Tsit5"]
