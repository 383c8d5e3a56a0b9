"""FMPy as the master: CVode on a model-exchange FMU, and a co-simulation of the controller
FMUs with the plant integrated between samples exactly as the project's sampled loop does
(resilient_dsc.realloop.loop.integrate_sampled: one SciPy solver per hold interval, the same
first-step carry), so the only difference left is the controller's C against its Python."""

from __future__ import annotations

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.sundials import CVodeSolver

from resilient_dsc.realloop.loop import sample_times
from resilient_dsc.sim.reference import METHODS


def _vr(md) -> dict[str, int]:
    return {v.name: v.valueReference for v in md.modelVariables}


def open_model(path, name: str):
    """A model-exchange FMU instantiated, initialised and in continuous-time mode."""
    md = read_model_description(path)
    fmu = FMU2Model(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.modelExchange.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    return md, fmu


def cvode_closed_loop(path, T: float, dt: float, rtol: float, names: list[str]):
    """``(t, values)``: FMPy's CVode (BDF) on the closed-loop FMU; ``values[name]`` on the grid.

    FMPy's CVodeSolver directly (simulate_fmu caps CVode at 500 steps per output interval,
    too few for Example 1's first milliseconds)."""
    md, fmu = open_model(path, "closed_loop")
    nx = md.numberOfContinuousStates
    solver = CVodeSolver(
        set_time=fmu.setTime,
        startTime=0.0,
        maxStep=T / 50.0,
        relativeTolerance=rtol,
        nx=nx,
        nz=0,
        get_x=fmu.getContinuousStates,
        set_x=fmu.setContinuousStates,
        get_dx=fmu.getDerivatives,
        get_z=fmu.getEventIndicators,
        get_nominals=fmu.getNominalsOfContinuousStates,
        input=None,
        maxNumSteps=10**9,
    )
    vr = _vr(md)
    refs = [vr[n] for n in names]
    grid = np.linspace(0.0, T, int(round(T / dt)) + 1)
    out = np.empty((grid.size, len(names)))
    out[0] = fmu.getReal(refs)
    t = 0.0
    for k in range(1, grid.size):
        solver.step(t, float(grid[k]))
        t = float(grid[k])
        fmu.setTime(t)
        out[k] = fmu.getReal(refs)
    fmu.terminate()
    fmu.freeInstance()
    return grid, {n: out[:, j] for j, n in enumerate(names)}


def open_slave(path, name="controller", callbacks=None):
    md = read_model_description(path)
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate(callbacks=callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return md, fmu


def cosimulate(plant, paths, Ts: float, T: float, opts) -> np.ndarray:
    """``u[k, i]`` of the controller FMUs (one per subsystem) in a loop with ``plant``.

    At each sample t_k: y_i = phi_i(t_k) x_i,1 is set, u_i read (direct feedthrough), the
    FMU steps over Ts; the plant (1) is integrated over [t_k, t_k+1) with u held."""
    N = plant.N
    slaves = [open_slave(p, f"c{i}") for i, p in enumerate(paths, 1)]
    vrs = [(_vr(md)[f"y{i}"], _vr(md)[f"u{i}"]) for i, (md, _) in enumerate(slaves, 1)]
    tk_all = sample_times(T, Ts)
    K = tk_all.size
    x1 = list(plant.offsets[:-1])
    x = plant.x0.astype(float)
    u_held = [0.0] * N
    nx = plant.n_states
    phi, dphi = [0.0] * N, [0.0] * N

    def fun(t, xs):
        dx = [0.0] * nx
        plant.rhs_into(t, xs.tolist(), u_held, dx)
        return np.array(dx)

    method = METHODS[opts.method]
    U = np.empty((K, N))
    h_prev = None
    for k in range(K):
        tk = float(tk_all[k])
        tk1 = min(float(k + 1) * Ts, T) if k + 1 < K else T
        plant.phi_into(tk, phi, dphi)
        for i, (_, fmu) in enumerate(slaves):
            fmu.setReal([vrs[i][0]], [phi[i] * x[x1[i]]])
            u_held[i] = fmu.getReal([vrs[i][1]])[0]
            fmu.doStep(currentCommunicationPoint=tk, communicationStepSize=Ts)
        U[k] = u_held
        if tk1 <= tk:
            break
        first = min(h_prev, tk1 - tk) if h_prev else None
        solver = method(
            fun,
            tk,
            x,
            tk1,
            rtol=opts.rtol,
            atol=opts.atol,
            max_step=opts.max_step,
            **({"first_step": first} if first else {}),
        )
        while solver.status == "running":
            solver.step()
        assert solver.status == "finished", solver.status
        h_prev = solver.h_abs if getattr(solver, "h_abs", None) else None
        x = solver.y.copy()
    for _, fmu in slaves:
        fmu.terminate()
        fmu.freeInstance()
    return U


__all__ = ["cosimulate", "cvode_closed_loop", "me_derivatives", "open_slave"]


def me_derivatives(path, points):
    """The closed-loop FMU's state derivatives at each ``(t, X)`` of ``points``."""
    md, fmu = open_model(path, "rhs")
    nx = md.numberOfContinuousStates
    x0 = np.zeros(nx)
    fmu.getContinuousStates(np.ctypeslib.as_ctypes(x0), nx)
    out = []
    for t, X in points:
        fmu.setTime(float(t))
        xs = np.ascontiguousarray(X, dtype=float)
        fmu.setContinuousStates(np.ctypeslib.as_ctypes(xs), nx)
        dx = np.zeros(nx)
        fmu.getDerivatives(np.ctypeslib.as_ctypes(dx), nx)
        out.append(dx)
    fmu.terminate()
    fmu.freeInstance()
    return x0, out
