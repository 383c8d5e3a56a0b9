"""Closed loops with real devices: continuous time with saturation/faults, and sampled data.

* :class:`DeviceClosedLoop` — the continuous-time loop of
  :class:`~resilient_dsc.sim.closed_loop.ClosedLoop` with the applied input ``sat(u_i)`` and
  the faulted sensitivity ``phi_i = h_i(t) phi0_i(t)``; integrated by the reference path.
* :func:`integrate_sampled` — sampled-data loop: at ``t_k = k Ts`` every controller gets its
  measured sample and returns ``u_k`` (:class:`~resilient_dsc.realloop.sampled.SampledController`),
  the zero-order hold applies ``sat(u_k)`` on ``[t_k, t_{k+1})`` and the plant (1) is integrated
  continuously in between by the SciPy method classes (same methods, tolerances and divergence
  test as :mod:`resilient_dsc.sim.reference`), one solver per hold interval, so every piece the
  solver sees is smooth.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..integrators import reference_solver
from ..sim.closed_loop import ClosedLoop
from ..sim.options import SolverOptions
from ..sim.reference import RawTrajectory, failure_record
from .options import RealLoopSpec
from .sampled import SampledController


def _health_functions(spec: RealLoopSpec):
    return [None if f is None else f.health for f in spec.faults]


class DeviceClosedLoop(ClosedLoop):
    """Continuous-time closed loop with actuator saturation and sensitivity faults.

    Controller i still sees only ``(t, y_i, own state)`` with ``y_i = h_i(t) phi0_i(t) x_{i,1}``;
    its commanded ``u_i`` is clipped to ``[-u_max_i, u_max_i]`` before it enters the plant.
    """

    def __init__(self, plant, controllers, spec: RealLoopSpec):
        super().__init__(plant, controllers)
        if spec.N != plant.N:
            raise ValueError(f"device spec for {spec.N} subsystems, plant has {plant.N}")
        self.spec = spec
        self._health = _health_functions(spec)
        self._umax = [a.u_max for a in spec.actuators]

    def sensitivity_into(self, t: float, phi: list) -> None:
        """The faulted sensitivity ``phi_i = h_i(t) phi0_i(t)``."""
        super().sensitivity_into(t, phi)
        for i, h in enumerate(self._health):
            if h is not None:
                phi[i] *= h(t)

    def actuate(self, i: int, u: float) -> float:
        """``sat(u_i)``: the commanded input clipped to ``[-u_max_i, u_max_i]``."""
        m = self._umax[i]
        return m if u > m else (-m if u < -m else u)


class SampledTrajectory(RawTrajectory):
    """:class:`RawTrajectory` plus the sample-held signals on the output grid."""

    def __init__(self, t, X, status, failure, stats, held: dict[str, np.ndarray]):
        super().__init__(t, X, status, failure, stats)
        self.held = held


def sample_times(T: float, Ts: float) -> np.ndarray:
    """``t_k = k Ts``, k = 0..K-1, with ``t_{K-1} < T <= K Ts`` (the last hold may be cut at T)."""
    K = max(1, int(math.ceil(T / Ts - 1e-9)))
    return np.arange(K) * Ts


def integrate_sampled(
    loop: ClosedLoop, spec: RealLoopSpec, t_grid: np.ndarray, opts: SolverOptions
) -> SampledTrajectory:
    """Sampled-data run of ``loop`` (plant + continuous controllers) with ``spec``'s devices.

    Returns the plant and controller states on ``t_grid`` (controller states are the ones held
    during the hold interval, i.e. the state the sample's ``u_k`` was computed from) and, in
    ``held``, per subsystem ``u`` (applied, after saturation), ``ucmd`` (commanded),
    ``ymeas`` (the sample the controller read), ``phi`` and ``y`` (the plant's true
    ``phi_i(t) x_{i,1}(t)``) on the grid. On divergence the arrays stop at the failure.
    """
    plant = loop.plant
    N, nx = plant.N, plant.n_states
    Ts = float(spec.sample_period)
    T = float(t_grid[-1])
    tk_all = sample_times(T, Ts)
    K = tk_all.size
    ctrls = [SampledController(c, Ts) for c in loop.controllers]
    noises = [s.noise.sequence(K, Ts) if s.noise is not None else np.zeros(K) for s in spec.sensors]
    health = _health_functions(spec)
    phi_fn = plant.phi_into
    x1 = list(plant.offsets[:-1])
    u_held = [0.0] * N
    nfev = 0

    def fun(t, x):
        nonlocal nfev
        nfev += 1
        dx = [0.0] * nx
        plant.rhs_into(t, x.tolist(), u_held, dx)  # (1) with the held input
        return np.array(dx)

    phi_buf, dphi_buf = [0.0] * N, [0.0] * N

    def phi_at(t: float) -> list[float]:
        phi_fn(t, phi_buf, dphi_buf)
        out = list(phi_buf)
        for i, h in enumerate(health):
            if h is not None:
                out[i] *= h(t)
        return out

    G = t_grid.size
    nc = loop.n_states - nx
    X_out = np.empty((G, loop.n_states))
    held = {name: np.empty((G, N)) for name in ("u", "ucmd", "ymeas", "phi", "y")}
    # interval of each grid point: t_k <= t < t_{k+1}; a point on a sample instant starts it
    kidx = np.minimum(np.floor(t_grid / Ts + 1e-9).astype(int), K - 1)
    x = plant.x0.astype(float)
    filled = 0
    status, failure = "ok", None
    method = reference_solver(opts.method)
    bound = opts.divergence_bound
    start = time.perf_counter()
    steps = 0
    h_prev = None
    cstate = np.empty(nc)
    ucmd = [0.0] * N
    ymeas = [0.0] * N
    t_fail, X_fail = None, None

    def record(r: int, t: float, xr: np.ndarray) -> None:
        X_out[r, :nx] = xr
        X_out[r, nx:] = cstate
        ph = phi_at(t)
        held["u"][r] = u_held
        held["ucmd"][r] = ucmd
        held["ymeas"][r] = ymeas
        held["phi"][r] = ph
        held["y"][r] = [ph[i] * xr[x1[i]] for i in range(N)]

    for k in range(K):
        tk = float(tk_all[k])
        tk1 = min(float(k + 1) * Ts, T) if k + 1 < K else T
        ph = phi_at(tk)
        pos = 0
        for i, c in enumerate(ctrls):
            ymeas[i] = spec.sensors[i].measure(ph[i] * x[x1[i]], float(noises[i][k]))
            if c.state is None:
                c.init(ymeas[i])
            cstate[pos : pos + c.state.size] = c.state
            pos += c.state.size
            ucmd[i] = c.step(tk, ymeas[i])
            u_held[i] = spec.actuators[i].apply(ucmd[i])
        big = np.abs(cstate)
        j = int(np.argmax(big)) if big.size else 0
        if big.size and not big[j] <= bound:
            status = "diverged" if np.isfinite(big[j]) else "nonfinite"
            failure = failure_record(
                nx + j, tk, float(cstate[j]), f"|value| exceeded the divergence bound {bound:g}"
            )
            t_fail, X_fail = tk, np.concatenate([x, cstate])
            break
        if not all(math.isfinite(v) for v in ucmd):
            i = next(i for i, v in enumerate(ucmd) if not math.isfinite(v))
            status = "nonfinite"
            failure = failure_record(x1[i], tk, None, f"the input u{i + 1} became NaN or infinite")
            break
        # grid points of this interval
        while filled < G and kidx[filled] == k and t_grid[filled] <= tk + 1e-12 * max(1.0, tk):
            record(filled, tk, x)
            filled += 1
        if tk1 <= tk:
            break
        first = min(h_prev, tk1 - tk) if h_prev else None
        try:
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
        except Exception as exc:  # noqa: BLE001 - reported as data
            status, failure = (
                "failed",
                failure_record(None, tk, None, f"solver could not start: {exc}"),
            )
            break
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
                    record(r, float(t_grid[r]), sol(float(t_grid[r])))
                filled = hi
            yabs = np.abs(solver.y)
            j = int(np.argmax(yabs))
            if not yabs[j] <= bound:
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
            t_fail, X_fail = float(solver.t), np.concatenate([solver.y, cstate])
            break
        h_prev = solver.h_abs if getattr(solver, "h_abs", None) else None
        x = solver.y.copy()
    if failure is None and filled < G:  # T on a sample instant after the last hold
        for r in range(filled, G):
            record(r, float(t_grid[r]), x)
        filled = G
    wall = time.perf_counter() - start
    t_out = t_grid[:filled].copy()
    X_res = X_out[:filled]
    held = {k: v[:filled] for k, v in held.items()}
    if failure is not None and t_fail is not None and (filled == 0 or t_fail > t_out[-1]):
        t_out = np.append(t_out, t_fail)
        X_res = np.vstack([X_res, X_fail])
        extra = {"u": u_held, "ucmd": ucmd, "ymeas": ymeas}
        ph = phi_at(t_fail)
        extra["phi"] = ph
        extra["y"] = [ph[i] * X_fail[x1[i]] for i in range(N)]
        held = {k: np.vstack([v, np.asarray(extra[k], float)]) for k, v in held.items()}
    stats = {
        "backend": "sampled",
        "method": opts.method,
        "rtol": opts.rtol,
        "atol": opts.atol,
        "max_step": opts.max_step,
        "nfev": nfev,
        "steps": steps,
        "status": status,
        "wall_s": wall,
        "sample_period": Ts,
        "samples": K,
    }
    return SampledTrajectory(t_out, X_res, status, failure, stats, held)
