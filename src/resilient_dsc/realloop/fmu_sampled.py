"""The real loop with a plant FMU: continuous devices, and the sampled-data loop.

Without a sample period the run is the continuous loop of :mod:`resilient_dsc.sim.fmu_path`
with the devices' hooks (sensor faults ``h_i(t)``, saturation ``u_max``). With one, as
:func:`resilient_dsc.realloop.loop.integrate_sampled` does for an expression plant: at
``t_k = k Ts`` every :class:`~.sampled.SampledController` reads its sample
``y_i(t_k) = h_i phi_i(t_k) x_{i,1}(t_k)`` (sensor model applied) and returns ``u_k``; the
zero-order hold applies ``sat(u_k)`` on ``[t_k, t_{k+1})`` and the plant advances:

* Model Exchange: the SciPy method class integrates the FMU's derivatives over the hold
  interval (one solver per interval, same tolerances and first step as the expression plant);
* Co-Simulation: ``fmi2DoStep`` over the interval (split at output-grid points inside it).

An FMI call that fails ends the run as ``failed`` with the FMU's message.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..fmuplant.instance import FmuError, FmuInstance
from ..fmuplant.loop import FmuClosedLoop
from ..sim.fmu_path import FMU_METHODS, run_fmu_loop, start_values
from ..sim.reference import METHODS, RawTrajectory, failure_record
from ..sim.simulate import assemble_result
from .loop import sample_times
from .options import RealLoopSpec
from .sampled import SampledController


class _Sampled(RawTrajectory):
    def __init__(self, t, X, status, failure, stats, held):
        super().__init__(t, X, status, failure, stats)
        self.held = held


def simulate_fmu_realloop(scenario, gains, controllers, spec: RealLoopSpec, t_grid, opts, info):
    """A real-loop run of ``scenario`` whose plant is an FMU (module docstring)."""
    from ..errors import InputError

    health = [None if f is None else f.health for f in spec.faults]
    if spec.sample_period is None:
        return run_fmu_loop(
            scenario,
            gains,
            t_grid,
            opts,
            assemble_result,
            info=info,
            health=health,
            u_max=[a.u_max for a in spec.actuators],
        )
    if scenario.plant_fmu.interface == "model_exchange" and opts.method not in FMU_METHODS:
        raise InputError(f"{scenario.source}: method: an FMU plant runs {', '.join(FMU_METHODS)}")
    info = dict(info)
    info["plant"] = f"FMU {scenario.plant_fmu.name} ({scenario.plant_fmu.interface})"
    raw, loop = _integrate(scenario, controllers, spec, health, t_grid, opts)
    held = {k: raw.held[k] for k in ("u", "y", "phi", "ucmd", "ymeas")}
    result = assemble_result(scenario, loop, raw, info, outputs=held)
    for i in range(len(controllers)):
        result.signals.setdefault(f"x{i + 1}_1", raw.held["x1"][:, i].copy())
    return result


def _integrate(scenario, controllers, spec, health, t_grid, opts):
    fspec = scenario.plant_fmu
    cs = fspec.interface == "co_simulation"
    N = len(controllers)
    Ts = float(spec.sample_period)
    T = float(t_grid[-1])
    tk_all = sample_times(T, Ts)
    K = tk_all.size
    ctrls = [SampledController(c, Ts) for c in controllers]
    noises = [s.noise.sequence(K, Ts) if s.noise is not None else np.zeros(K) for s in spec.sensors]
    G = t_grid.size
    held = {k: np.full((G, N), np.nan) for k in ("u", "ucmd", "ymeas", "phi", "y", "x1")}
    status, failure = "ok", None
    bound = opts.divergence_bound
    u_held, ucmd, ymeas = [0.0] * N, [0.0] * N, [0.0] * N
    nfev = steps = 0
    start = time.perf_counter()
    try:
        fmu = FmuInstance(fspec, start_values(scenario), float(t_grid[0]), tolerance=opts.rtol)
    except FmuError as exc:
        fmu = None
        status, failure = "failed", failure_record(None, float(t_grid[0]), None, str(exc))
    loop = None
    if fmu is not None:
        loop = FmuClosedLoop(
            fmu, controllers, [s.model.sensitivity for s in scenario.subsystems], scenario.orders
        )
    nx = fmu.nx if fmu is not None else 0
    nc = sum(c.n_states for c in controllers)
    X_out = np.full((G, nx + nc), np.nan)
    cstate = np.zeros(nc)
    phi_buf = [0.0] * N

    def phi_at(t):
        loop.sensitivity_into(t, phi_buf)
        out = list(phi_buf)
        for i, h in enumerate(health):
            if h is not None:
                out[i] *= h(t)
        return out

    def record(r, t, x, out):
        X_out[r, :nx] = x
        X_out[r, nx:] = cstate
        ph = phi_at(t)
        held["u"][r], held["ucmd"][r], held["ymeas"][r] = u_held, ucmd, ymeas
        held["phi"][r] = ph
        held["y"][r] = [ph[i] * out[i] for i in range(N)]
        held["x1"][r] = out

    def fun(t, x):
        nonlocal nfev
        nfev += 1
        fmu.outputs_at(t, x)
        return fmu.derivatives(u_held)

    kidx = np.minimum(np.floor(t_grid / Ts + 1e-9).astype(int), K - 1)
    filled = 0
    x = fmu.x0.copy() if fmu is not None else np.zeros(0)
    method = None if cs else METHODS[opts.method]
    h_prev = None
    t_now = float(t_grid[0])
    try:
        for k in range(K if fmu is not None else 0):
            tk = float(tk_all[k])
            tk1 = min(float(k + 1) * Ts, T) if k + 1 < K else T
            t_now = tk
            out = fmu.outputs() if cs else fmu.outputs_at(tk, x)
            ph = phi_at(tk)
            pos = 0
            for i, c in enumerate(ctrls):
                ymeas[i] = spec.sensors[i].measure(ph[i] * out[i], float(noises[i][k]))
                if c.state is None:
                    c.init(ymeas[i])
                cstate[pos : pos + c.state.size] = c.state
                pos += c.state.size
                ucmd[i] = c.step(tk, ymeas[i])
                u_held[i] = spec.actuators[i].apply(ucmd[i])
            big = np.abs(np.concatenate([cstate, out]))
            j = int(np.argmax(big))
            if not big[j] <= bound:
                status = "diverged" if np.isfinite(big[j]) else "nonfinite"
                idx = nx + j if j < nc else None
                failure = failure_record(
                    idx, tk, float(big[j]), f"|value| exceeded the divergence bound {bound:g}"
                )
                break
            if not all(math.isfinite(v) for v in ucmd):
                i = next(i for i, v in enumerate(ucmd) if not math.isfinite(v))
                status = "nonfinite"
                failure = failure_record(
                    None, tk, None, f"the input u{i + 1} became NaN or infinite"
                )
                break
            while filled < G and kidx[filled] == k and t_grid[filled] <= tk + 1e-12 * max(1.0, tk):
                record(filled, tk, x, out)
                filled += 1
            if tk1 <= tk:
                break
            if cs:
                while filled < G and kidx[filled] == k and t_grid[filled] < tk1:
                    tp = float(t_grid[filled])
                    fmu.do_step(u_held, tp - fmu.time)
                    steps += 1
                    record(filled, tp, x, fmu.outputs())
                    filled += 1
                fmu.do_step(u_held, tk1 - fmu.time)
                fmu.time = tk1  # no drift of the communication points
                steps += 1
                continue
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
            while True:
                message = solver.step()
                if solver.status == "failed":
                    status = "failed"
                    failure = failure_record(None, float(solver.t), None, str(message))
                    break
                steps += 1
                if opts.max_nfev is not None and nfev > opts.max_nfev:
                    status = "failed"
                    failure = failure_record(
                        None,
                        float(solver.t),
                        None,
                        f"more than max_nfev = {opts.max_nfev} right-hand-side calls",
                    )
                    break
                hi = filled
                while hi < G and kidx[hi] == k and t_grid[hi] <= solver.t:
                    hi += 1
                if hi > filled:
                    sol = solver.dense_output()
                    for r in range(filled, hi):
                        tr = float(t_grid[r])
                        xr = sol(tr)
                        record(r, tr, xr, fmu.outputs_at(tr, xr))
                    filled = hi
                yabs = np.abs(solver.y)
                j = int(np.argmax(yabs)) if yabs.size else 0
                if yabs.size and not yabs[j] <= bound:
                    status = "diverged" if np.isfinite(yabs[j]) else "nonfinite"
                    failure = failure_record(
                        j,
                        float(solver.t),
                        float(solver.y[j]),
                        f"|value| exceeded the divergence bound {bound:g}",
                    )
                    break
                if solver.status == "finished":
                    break
            if failure is not None:
                break
            h_prev = solver.h_abs if getattr(solver, "h_abs", None) else None
            x = solver.y.copy()
        if failure is None and fmu is not None and filled < G:  # T on a sample instant
            out = fmu.outputs() if cs else fmu.outputs_at(T, x)
            for r in range(filled, G):
                record(r, float(t_grid[r]), x, out)
            filled = G
    except FmuError as exc:
        status, failure = "failed", failure_record(None, max(t_now, fmu.time), None, str(exc))
    finally:
        if fmu is not None:
            fmu.close()
    keep = max(filled, 1)
    stats = {
        "backend": "sampled",
        "plant": "fmu",
        "interface": fspec.interface,
        "method": "fmi2DoStep" if cs else opts.method,
        "rtol": opts.rtol,
        "atol": opts.atol,
        "nfev": nfev,
        "steps": steps,
        "status": status,
        "wall_s": time.perf_counter() - start,
        "sample_period": Ts,
        "samples": K,
    }
    raw = _Sampled(
        t_grid[:keep].copy(),
        X_out[:keep],
        status,
        failure,
        stats,
        {k: v[:keep] for k, v in held.items()},
    )
    if loop is None:
        loop = _NamesOnly(controllers, scenario.orders)
    return raw, loop


class _NamesOnly:
    """Names for the result of a run whose FMU never started."""

    def __init__(self, controllers, orders):
        from ..fmuplant.loop import FmuPlantView

        self.controllers = controllers
        self.plant = FmuPlantView(len(controllers), tuple(orders), 0, ())

    def state_names(self):
        names = []
        for i, c in enumerate(self.controllers, 1):
            names += c.state_names(i)
        return names

    def subsystem_of(self, index):
        return None
