"""The continuous closed loop around a Model Exchange plant FMU.

State layout ``X = [x (the FMU's continuous states, its order); c_1; ...; c_N]``, as
:class:`resilient_dsc.sim.closed_loop.ClosedLoop` with the FMU in place of (1). One evaluation
of ``dX/dt`` at ``(t, X)``: set the FMU's time and states, read its outputs ``x_{i,1}``;
``y_i = phi_i(t) x_{i,1}`` (1); controller ``i`` gets ``(t, y_i, own state)`` only (A1) and
returns ``u_i`` and its derivatives; set the inputs ``u_i`` (after the actuator hook) and read
the FMU's derivatives. The controllers do not see that the plant is an FMU.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..control import LocalController
from ..expr import EMIT_NAMESPACE, Expr, emit
from .instance import FmuInstance

_STATE = re.compile(r"^x(\d+)_(\d+)$")


@dataclass(frozen=True)
class FmuPlantView:
    """What a result needs to know of the plant: N, the controllers' orders, the states."""

    N: int
    orders: tuple[int, ...]
    n_states: int
    names: tuple[str, ...]

    def state_names(self) -> list[str]:
        return list(self.names)


def sensitivity_function(exprs: list[Expr]):
    """``phi_into(t, phi)`` writing phi_i(t) of (1) from the validated expression trees."""
    lines = ["def phi_all(t, phi):"]
    lines += [f"    phi[{i}] = {emit(e, {'t': 't'})}" for i, e in enumerate(exprs)]
    namespace = dict(EMIT_NAMESPACE)
    # generated from the safe trees by ``emit`` (numbers, t, operators, whitelisted functions)
    exec(compile("\n".join(lines) + "\n", "<resilient_dsc.fmu_phi>", "exec"), namespace)  # noqa: S102
    return namespace["phi_all"]


class FmuClosedLoop:
    """A Model Exchange plant FMU (an initialised :class:`FmuInstance`) + local controllers.

    ``health[i](t)`` (optional) multiplies phi_i (sensor faults) and ``u_max[i]`` (optional)
    saturates u_i, as :class:`resilient_dsc.realloop.loop.DeviceClosedLoop` does.
    """

    def __init__(
        self,
        fmu: FmuInstance,
        controllers: list[LocalController],
        sensitivities: list[Expr],
        orders: tuple[int, ...],
        health=None,
        u_max=None,
    ):
        self.fmu = fmu
        self.controllers = list(controllers)
        self._phi = sensitivity_function(sensitivities)
        N = len(controllers)
        nx = fmu.nx
        sizes = [c.n_states for c in controllers]
        self.ctrl_offsets = tuple(int(v) for v in nx + np.concatenate([[0], np.cumsum(sizes)]))
        self.n_states = self.ctrl_offsets[-1]
        self._bounds = [(self.ctrl_offsets[i], self.ctrl_offsets[i + 1]) for i in range(N)]
        names = fmu.spec.state_names
        if len(names) != nx:
            names = tuple(f"fmu_state{k + 1}" for k in range(nx))
        self.plant = FmuPlantView(N, tuple(orders), nx, tuple(names))
        self._health = list(health) if health is not None else [None] * N
        self._umax = list(u_max) if u_max is not None else [None] * N
        self._phi_l = [0.0] * N
        self.nfev = 0

    # --------------------------------------------------------------- hooks
    def sensitivity_into(self, t: float, phi: list) -> None:
        self._phi(t, phi)
        for i, h in enumerate(self._health):
            if h is not None:
                phi[i] *= h(t)

    def actuate(self, i: int, u: float) -> float:
        m = self._umax[i]
        if m is None:
            return u
        return m if u > m else (-m if u < -m else u)

    # --------------------------------------------------------------- loop
    def state_names(self) -> list[str]:
        names = self.plant.state_names()
        for i, c in enumerate(self.controllers, 1):
            names += c.state_names(i)
        return names

    def subsystem_of(self, index: int) -> int | None:
        """1-based subsystem of state entry ``index`` (None: an FMU state not named x{i}_{j})."""
        nx = self.plant.n_states
        if index < nx:
            m = _STATE.match(self.plant.names[index])
            return int(m.group(1)) if m and 1 <= int(m.group(1)) <= self.plant.N else None
        return int(np.searchsorted(self.ctrl_offsets, index, side="right"))

    def initial_state(self, t0: float = 0.0) -> np.ndarray:
        """``X(0)``: the FMU's state after initialization, controllers from their y_i(0)."""
        nx = self.plant.n_states
        X = np.zeros(self.n_states)
        X[:nx] = self.fmu.x0
        phi = list(self._phi_l)
        self.sensitivity_into(t0, phi)
        out = self.fmu.outputs_at(t0, X[:nx])
        for i, c in enumerate(self.controllers):
            a, b = self._bounds[i]
            X[a:b] = c.init(float(phi[i] * out[i]))
        return X

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        """dX/dt of the closed loop (module docstring)."""
        self.nfev += 1
        nx = self.plant.n_states
        Xl = X.tolist()
        dX = [0.0] * self.n_states
        phi = self._phi_l
        self.sensitivity_into(t, phi)
        out = self.fmu.outputs_at(t, X[:nx])
        u = [0.0] * len(self.controllers)
        for i, c in enumerate(self.controllers):
            a, b = self._bounds[i]
            ds = [0.0] * (b - a)
            u[i] = self.actuate(i, c.rhs(t, phi[i] * out[i], Xl[a:b], ds))
            dX[a:b] = ds
        dX[:nx] = self.fmu.derivatives(u).tolist()
        return np.array(dX)

    def signals_at(self, t: float, X: np.ndarray) -> tuple[list, list, list, list, list]:
        """``(u, ucmd, y, phi, x1)`` at one instant (recording; no state changes)."""
        nx = self.plant.n_states
        phi = list(self._phi_l)
        self.sensitivity_into(t, phi)
        out = self.fmu.outputs_at(t, X[:nx])
        ucmd, u, y = [], [], []
        for i, c in enumerate(self.controllers):
            a, b = self._bounds[i]
            yi = phi[i] * out[i]
            scratch = [0.0] * (b - a)
            ui = c.rhs(t, yi, X[a:b].tolist(), scratch)
            ucmd.append(ui)
            u.append(self.actuate(i, ui))
            y.append(yi)
        return u, ucmd, y, phi, out

    def outputs(self, t: float, X: np.ndarray):
        """``(u, y, phi)`` at one instant, ``u`` as applied (as ClosedLoop.outputs)."""
        u, _, y, phi, _ = self.signals_at(t, X)
        return np.asarray(u), np.asarray(y), np.asarray(phi)
