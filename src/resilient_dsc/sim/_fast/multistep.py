"""Python side of the compiled multistep integrator LSODA (``multistep_src``).

LSODA (ODEPACK; Hindmarsh 1983, Petzold 1983) switches between the variable-order Adams
methods (orders 1..12, functional iteration) and BDF (orders 1..5, chord Newton with a dense
finite-difference Jacobian) as the problem turns stiff and back. ``multistep_src`` ports the
version SciPy runs behind ``solve_ivp(method="LSODA")``, so the compiled and the reference
backend integrate with the same method under the same name.
"""

from __future__ import annotations

import numpy as np

from .contract import L_NJE, L_NSWITCH, MultistepTableau

#: methods of ``multistep_src`` (the compiled backend's Adams/BDF integrator)
MULTISTEP_METHODS = ("LSODA",)

#: the Adams stability bounds of orders 1..12 (``sm1`` of ODEPACK's ``stoda``)
_SM1 = np.array([0.5, 0.575, 0.55, 0.45, 0.35, 0.25, 0.2, 0.15, 0.1, 0.075, 0.05, 0.025])


def multistep_tableau(method: str = "LSODA") -> MultistepTableau:
    """The record ``(sm1,)``: the constants the compiled LSODA reads (the rest is built in
    ``cfode``)."""
    if method not in MULTISTEP_METHODS:
        raise ValueError(f"not a multistep method: {method!r}")
    return MultistepTableau(sm1=_SM1.copy())


#: slots of the LSODA carry ``C`` that ``result.stats`` reports (:mod:`.contract`): Jacobians
#: evaluated and switches between Adams and BDF
CARRY_JACOBIANS, CARRY_SWITCHES = L_NJE, L_NSWITCH
