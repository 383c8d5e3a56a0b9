"""Export the plant (1) and the local controllers as python-control ``NonlinearIOSystem`` s.

Signals follow python-control's conventions and this project's 1-based names:

* plant: inputs ``u1..uN``, outputs ``y1..yN`` with ``y_i = phi_i(t) x_{i,1}`` (1), states
  ``x{i}_{j}``; ``dx/dt`` is :meth:`resilient_dsc.model.Plant.f` (with ``sat(u)`` and the faulted
  ``phi`` when the scenario has ``[actuator]``/``[fault]`` tables, as in the reference path);
* controller i: input ``y{i}``, output ``u{i}`` (the *commanded* input; the plant applies
  ``sat(u_i)``), states as in
  :meth:`~resilient_dsc.control.LocalController.state_names` (``xhat{i}_{j}``, ``nubar{i}_{j}``,
  ``Pihat{i}``); its update and output functions call the law's ``rhs`` (the single source).

``control.interconnect`` wires them by name (:func:`interconnect_closed_loop`). The export is
the continuous-time loop; sampled data, noise and quantisation are not represented (a clear
error says so).
"""

from __future__ import annotations

import numpy as np

from ..control import make_controller
from ..errors import InputError
from ..scenarios import Scenario, load_scenario


def _control():
    try:
        import control
    except ImportError as exc:  # pragma: no cover - optional extra
        raise InputError(
            f"interop: python-control is not installed ({exc}); "
            "pip install 'resilient-dsc[control]'"
        ) from None
    return control


def _parts(scenario, controller):
    from ..realloop.options import realloop_spec
    from ..realloop.simulate import ideal_scenario
    from ..sim.simulate import resolve_gains

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    spec = realloop_spec(scenario)
    if spec.sample_period is not None or not all(s.ideal for s in spec.sensors):
        raise InputError(
            f"{scenario.source}: sample_period: the python-control export is the continuous-time "
            "loop; remove sample_period and sensor noise/quantum to export it"
        )
    gains = resolve_gains(ideal_scenario(scenario), controller)
    return scenario, spec, [make_controller(g) for g in gains]


def to_control(scenario: Scenario | str, controller: str | None = None):
    """``(plant_sys, [ctrl_sys_1, ..., ctrl_sys_N])`` as ``control.NonlinearIOSystem``.

    Parameters
    ----------
    scenario : Scenario or str
        Scenario or shipped name.
    controller : {"proposed", "nonadaptive", "domination"}, optional
        Override every subsystem's controller (as in :func:`resilient_dsc.simulate`).
    """
    ct = _control()
    scenario, spec, ctrls = _parts(scenario, controller)
    plant = scenario.plant
    N = plant.N
    x1 = list(plant.offsets[:-1])
    health = [None if f is None else f.health for f in spec.faults]
    umax = np.array([a.u_max for a in spec.actuators])

    def phi(t):
        p, _ = plant.phi(t)
        for i, h in enumerate(health):
            if h is not None:
                p[i] *= h(t)
        return p

    def plant_update(t, x, u, params):
        return plant.f(t, np.asarray(x, float), np.clip(np.asarray(u, float), -umax, umax))

    def plant_output(t, x, u, params):
        return phi(t) * np.asarray(x)[x1]

    plant_sys = ct.nlsys(
        plant_update,
        plant_output,
        name="plant",
        inputs=[f"u{i}" for i in range(1, N + 1)],
        outputs=[f"y{i}" for i in range(1, N + 1)],
        states=plant.state_names(),
    )
    systems = []
    for i, c in enumerate(ctrls, 1):
        systems.append(_controller_sys(ct, c, i))
    return plant_sys, systems


def _controller_sys(ct, c, i: int):
    def update(t, s, y, params, c=c):
        d = np.empty(c.n_states)
        c.rhs(t, float(np.asarray(y).reshape(-1)[0]), np.asarray(s, float), d)
        return d

    def output(t, s, y, params, c=c):
        d = np.empty(c.n_states)
        return np.array([c.rhs(t, float(np.asarray(y).reshape(-1)[0]), np.asarray(s, float), d)])

    return ct.nlsys(
        update,
        output,
        name=f"controller{i}",
        inputs=[f"y{i}"],
        outputs=[f"u{i}"],
        states=c.state_names(i),
    )


def interconnect_closed_loop(scenario: Scenario | str, controller: str | None = None):
    """The closed loop as ``control.InterconnectedSystem``: no external inputs; outputs
    ``y1..yN, u1..uN``; states ordered plant, controller 1, ..., controller N (as
    :func:`initial_state`), labelled ``plant_x1_1``, ``controller1_xhat1_1``, ... (python-control
    prefixes the subsystem name). Wiring by signal name (``u{i}``, ``y{i}``)."""
    ct = _control()
    plant_sys, ctrls = to_control(scenario, controller)
    N = len(ctrls)
    outputs = [f"y{i}" for i in range(1, N + 1)] + [f"u{i}" for i in range(1, N + 1)]
    return ct.interconnect(
        [plant_sys, *ctrls], inplist=[], outlist=outputs, outputs=outputs, name="closed_loop"
    )


def initial_state(scenario: Scenario | str, controller: str | None = None) -> np.ndarray:
    """``X(0)`` of :func:`interconnect_closed_loop`: plant ``x0``, then each controller's
    ``init(y_i(0))`` (docs/method.md §3), with ``y_i(0) = phi_i(0) x_{i,1}(0)``."""
    scenario, spec, ctrls = _parts(scenario, controller)
    plant = scenario.plant
    x0 = plant.x0
    p, _ = plant.phi(0.0)
    parts = [x0]
    for i, c in enumerate(ctrls):
        f = spec.faults[i]
        h = 1.0 if f is None else f.health(0.0)
        parts.append(np.asarray(c.init(h * p[i] * x0[plant.offsets[i]]), float))
    return np.concatenate(parts)
