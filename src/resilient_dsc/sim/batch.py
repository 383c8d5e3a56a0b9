"""``simulate_batch``: many variations of one scenario, in parallel, metrics out.

A *variation* is a dict; every key is optional (``{}`` is the scenario itself):

==================  ========================================================================
``x0``              plant initial state, one list per subsystem: ``[[0.7, 0], [0.5, 0.4], ...]``
``x0_scale``        factor on the plant initial state (applied after ``x0``)
``gains``           controller-parameter overrides: a dict applied to every subsystem
                    (``{"rho": 20, "alpha": [4, 2]}``) or a list with one dict (or ``None``)
                    per subsystem; field names of :class:`~resilient_dsc.ProposedGains` /
                    :class:`~resilient_dsc.DominationGains`, validated as there
``phi_amplitude``   scales each sensitivity about 1: ``phi_i -> 1 + a_i (phi_i - 1)``; a number
                    (all subsystems) or one number per subsystem
``phi_sine``        replaces every sensitivity by ``phi_i(t) = 1 + a sin(w t + p_i)`` (the sweep
                    and tuning axes): ``{"amplitude": a, "frequency": w, "phase": p}`` with
                    ``phase`` one number or one per subsystem (default 0); not together with
                    ``phi_amplitude``
==================  ========================================================================

With ``backend="compiled"`` the runs go to ``workers`` threads (all cores), each run a whole
run of the compiled engine (:func:`~resilient_dsc.sim.compiled.run_batch`: the entry points
:func:`simulate` calls, so a batch compiles nothing more) reducing its own trajectory to the
metrics of :meth:`SimulationResult.summary` inside compiled code: no trajectory is kept, so
memory stays flat (a ring of 10^4 pendulums needs a few hundred MB). ``backend="reference"``
runs the same variations one by one through :func:`~resilient_dsc.simulate` (for checks).
``return_trajectories=True`` runs each variation through ``simulate`` and also returns its
:class:`SimulationResult`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from typing import Any

import numpy as np

from ..control import DominationGains, GainError, Gains, ProposedGains
from ..errors import InputError
from ..expr import Binary, Call, Expr, Num, Var
from ..scenarios import Scenario, load_scenario
from ._fast.contract import (
    BI_FIDX,
    BI_FTIME,
    BI_FVAL,
    BI_NFEV,
    BI_REJ,
    BI_STATUS,
    BI_STEPS,
    MET_IAE,
    MET_MAX_U,
    MET_PIHAT,
    MET_SETTLING,
    MET_UB,
    PH_AMP,
    PH_COLUMNS,
    PH_FREQ,
    PH_MODE,
    PH_PHASE,
    PH_SCALE,
    PH_SINE,
)
from .choice import PROBE_GAIN as PROBE_GAIN  # re-exported (documented here)
from .choice import (
    PROBE_METHOD,
    choose_method,
    explicit_choice,
    probe_applies,
    probe_budget,
    probe_picks,
    probe_verdict,
)
from .choice import PROBE_MIN_RUNS as PROBE_MIN_RUNS
from .choice import PROBE_RUNS as PROBE_RUNS
from .options import SolverOptions
from .result import STATUS_MESSAGES
from .simulate import BACKENDS, require_ideal, resolve_gains, run_loop, run_settings

VARIATION_KEYS = ("x0", "x0_scale", "gains", "phi_amplitude", "phi_sine")
SINE_KEYS = ("amplitude", "frequency", "phase")
CHUNK = 256  #: progress is reported every this many finished runs


# ----------------------------------------------------------------------------- variations
def _fail(k: int, key: str, msg: str):
    raise InputError(f"variations[{k}]: {key}: {msg}")


def _per_subsystem(k: int, key: str, value, N: int) -> list:
    if isinstance(value, list | tuple):
        if len(value) != N:
            _fail(k, key, f"expected one entry per subsystem ({N}), got {len(value)}")
        return list(value)
    return [value] * N


def variation_x0(scenario: Scenario, var: Mapping, k: int) -> list[tuple[float, ...]]:
    """Plant initial states of variation ``k`` (``x0`` then ``x0_scale``)."""
    x0 = [s.model.x0 for s in scenario.subsystems]
    if "x0" in var:
        given = var["x0"]
        if not isinstance(given, list | tuple) or len(given) != scenario.N:
            _fail(k, "x0", f"expected {scenario.N} lists (one per subsystem), got {given!r}")
        out = []
        for i, (xi, old) in enumerate(zip(given, x0, strict=True), 1):
            try:
                xi = tuple(float(v) for v in xi)
            except (TypeError, ValueError):
                _fail(k, f"x0[{i}]", f"expected a list of numbers, got {xi!r}")
            if len(xi) != len(old):
                _fail(k, f"x0[{i}]", f"subsystem {i} has {len(old)} states, got {len(xi)}")
            if not all(math.isfinite(v) for v in xi):
                _fail(k, f"x0[{i}]", f"values must be finite, got {xi}")
            out.append(xi)
        x0 = out
    if "x0_scale" in var:
        a = var["x0_scale"]
        if isinstance(a, bool) or not isinstance(a, int | float) or not math.isfinite(a):
            _fail(k, "x0_scale", f"expected a finite number, got {a!r}")
        x0 = [tuple(a * v for v in xi) for xi in x0]
    return x0


def variation_gains(base: list[Gains], var: Mapping, k: int) -> list[Gains]:
    """Controller gains of variation ``k`` (``gains`` overrides on the resolved gains)."""
    if "gains" not in var:
        return base
    over = _per_subsystem(k, "gains", var["gains"], len(base))
    out = []
    for i, (g, o) in enumerate(zip(base, over, strict=True), 1):
        if o is None or o == {}:
            out.append(g)
            continue
        if not isinstance(o, Mapping):
            _fail(k, f"gains[{i}]", f"expected a dict of gain fields, got {o!r}")
        known = {f.name for f in fields(g)} - {"adaptive", "n"}
        bad = sorted(set(o) - known)
        if bad:
            _fail(k, f"gains[{i}].{bad[0]}", f"unknown field (known: {', '.join(sorted(known))})")
        try:
            out.append(replace(g, **{key: _tuple_if_list(v) for key, v in o.items()}))
        except GainError as exc:
            _fail(k, f"gains[{i}].{exc.field}", exc.message)
    return out


def _tuple_if_list(v):
    return tuple(v) if isinstance(v, list) else v


def variation_amplitudes(N: int, var: Mapping, k: int) -> np.ndarray:
    if "phi_amplitude" not in var:
        return np.ones(N)
    vals = _per_subsystem(k, "phi_amplitude", var["phi_amplitude"], N)
    for i, v in enumerate(vals, 1):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            _fail(k, f"phi_amplitude[{i}]", f"expected a finite number, got {v!r}")
    return np.asarray(vals, dtype=float)


def _finite(k: int, key: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        _fail(k, key, f"expected a finite number, got {v!r}")
    return float(v)


def variation_sine(N: int, var: Mapping, k: int) -> tuple[float, float, list[float]] | None:
    """``(a, w, [p_1..p_N])`` of the ``phi_sine`` key of variation ``k`` (None without it)."""
    if "phi_sine" not in var:
        return None
    sine = var["phi_sine"]
    if not isinstance(sine, Mapping):
        _fail(k, "phi_sine", f"expected a dict with {', '.join(SINE_KEYS)}, got {sine!r}")
    bad = sorted(set(sine) - set(SINE_KEYS))
    if bad:
        _fail(k, f"phi_sine.{bad[0]}", f"unknown key (known: {', '.join(SINE_KEYS)})")
    for key in ("amplitude", "frequency"):
        if key not in sine:
            _fail(k, f"phi_sine.{key}", "missing")
    a = _finite(k, "phi_sine.amplitude", sine["amplitude"])
    w = _finite(k, "phi_sine.frequency", sine["frequency"])
    if not 0 <= a < 1:
        _fail(k, "phi_sine.amplitude", f"must be in [0, 1) so that phi_i > 0 (A3), got {a}")
    phases = _per_subsystem(k, "phi_sine.phase", sine.get("phase", 0.0), N)
    p = [_finite(k, f"phi_sine.phase[{i}]", v) for i, v in enumerate(phases, 1)]
    if "phi_amplitude" in var:
        _fail(k, "phi_sine", "phi_sine replaces phi_i; it cannot be combined with phi_amplitude")
    return a, w, p


def sine_sensitivity(a: float, w: float, p: float) -> Expr:
    """phi(t) = 1 + a sin(w t + p) as an expression tree (the sweep and tuning axes)."""
    arg = Binary("+", Binary("*", Num(float(w)), Var("t")), Num(float(p)))
    return Binary("+", Num(1.0), Binary("*", Num(float(a)), Call("sin", (arg,))))


def variation_overrides(N: int, var: Mapping, k: int) -> np.ndarray:
    """The driver's sensitivity override ``PH`` (N, 4) of variation ``k`` (its columns:
    :data:`._fast.contract.PH_COLUMNS`)."""
    ph = np.zeros((N, len(PH_COLUMNS)))
    sine = variation_sine(N, var, k)
    if sine is None:
        ph[:, PH_MODE] = PH_SCALE
        ph[:, PH_AMP] = variation_amplitudes(N, var, k)
        return ph
    ph[:, PH_MODE] = PH_SINE
    ph[:, PH_AMP], ph[:, PH_FREQ], ph[:, PH_PHASE] = sine
    return ph


def check_variation(var, k: int) -> Mapping:
    if not isinstance(var, Mapping):
        _fail(k, "variation", f"expected a dict, got {type(var).__name__}")
    for key in var:
        if key not in VARIATION_KEYS:
            _fail(k, str(key), f"unknown variation key (known: {', '.join(VARIATION_KEYS)})")
    return var


def apply_variation(scenario: Scenario, var: Mapping, k: int = 0, controller=None) -> Scenario:
    """The scenario that variation ``var`` describes (what the reference backend runs)."""
    check_variation(var, k)
    gains = variation_gains(resolve_gains(scenario, controller), var, k)
    x0 = variation_x0(scenario, var, k)
    subs = tuple(
        replace(s, model=replace(s.model, x0=xi))
        for s, xi in zip(scenario.subsystems, x0, strict=False)
    )
    out = scenario.replace(subsystems=subs).with_gains(gains)
    sine = variation_sine(scenario.N, var, k)
    if sine is not None:
        a, w, p = sine
        return out.with_sensitivities([sine_sensitivity(a, w, pi) for pi in p])
    amp = variation_amplitudes(scenario.N, var, k)
    if np.any(amp != 1.0):
        exprs = [
            s.model.sensitivity
            if a == 1.0
            else Binary(
                "+",
                Num(1.0),
                Binary("*", Num(float(a)), Binary("-", s.model.sensitivity, Num(1.0))),
            )
            for s, a in zip(out.subsystems, amp, strict=False)
        ]
        out = out.with_sensitivities(exprs)
    return out


# ----------------------------------------------------------------------------- running
def simulate_batch(
    scenario: Scenario | str,
    variations: Sequence[Mapping[str, Any]],
    *,
    controller: str | None = None,
    backend: str = "compiled",
    workers: int | None = None,
    return_trajectories: bool = False,
    horizon: float | None = None,
    output_step: float | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_step: float | None = None,
    divergence_bound: float | None = None,
    max_nfev: int | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run every variation of ``scenario``; return one dict of metrics per run, in order.

    Parameters
    ----------
    scenario : Scenario or str
        The base scenario (or a shipped name / path / ``"ring:N"``).
    variations : list of dict
        See the module docstring for the keys (``x0``, ``x0_scale``, ``gains``,
        ``phi_amplitude``).
    controller : {"proposed", "nonadaptive", "domination"}, optional
        Controller override for all runs (as in :func:`simulate`; ``domination`` without ``L``
        runs the gain rule once, on the base scenario).
    backend : {"compiled", "reference"}
    workers : int, optional
        Threads for the compiled backend (default: all cores Numba sees).
    return_trajectories : bool
        Also return each run's :class:`SimulationResult` under ``"result"`` (runs one by one).
    horizon, output_step, method, rtol, atol, max_step, divergence_bound, max_nfev
        As in :func:`simulate`; with ``method`` unset the method is the one
        :func:`simulate`'s automatic choice takes for the base scenario (so a run of the batch
        takes the steps of the same run through ``simulate``), except that a compiled batch
        of at least :data:`PROBE_MIN_RUNS` runs whose variations keep the gains measures LSODA
        against it on :data:`PROBE_RUNS` of its own runs and takes LSODA when it needs at most
        :data:`PROBE_GAIN` of the right-hand-side calls on every one; each run's ``stats``
        names the ``method`` and the ``choice``.
    progress : bool
        Print ``batch: done/total runs`` to stderr between chunks.

    Returns
    -------
    list of dict
        ``{"run", "status", "message", "failure", "stats": {nfev, steps, rejected},
        "subsystems": [per-subsystem dicts with the keys of SimulationResult.summary()]}``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    variations = [check_variation(v, k) for k, v in enumerate(variations)]
    grid, opts = run_settings(
        scenario,
        horizon,
        output_step,
        method=method,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        divergence_bound=divergence_bound,
        max_nfev=max_nfev,
    )
    if scenario.plant_fmu is not None:  # an FMU plant: run by run, each its own FMU instance
        return _fmu_runs(
            scenario,
            variations,
            controller,
            backend,
            grid,
            opts,
            method is not None,
            progress,
            return_trajectories,
        )
    choice = "as given"
    if method is None:  # simulate's automatic choice of the method: the same steps
        chosen, why = _choose(
            scenario, variations, controller, backend, workers, grid, opts, return_trajectories
        )
        opts = replace(opts, method=chosen)
        choice = f"auto: {chosen}: {why}"
    if backend == "reference" or return_trajectories:
        runs = _one_by_one(scenario, variations, controller, backend, grid, opts, progress)
    else:
        runs = _compiled(scenario, variations, controller, workers, grid, opts, progress)
    for run in runs:
        run["stats"].update(method=opts.method, choice=choice)
    return runs


def batch_method(
    scenario: Scenario | str,
    variations: Sequence[Mapping[str, Any]],
    *,
    controller: str | None = None,
    workers: int | None = None,
    **settings: Any,
) -> tuple[str, str]:
    """``(method, why)``: the method a compiled :func:`simulate_batch` of ``variations`` with no
    method named takes (``settings``: its ``horizon``, ``rtol``, ... keywords), so that a
    caller splitting one study into many batches (a sweep's tasks) can choose once for all of
    them; probing LSODA runs up to ``2 * PROBE_RUNS`` of the variations."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    variations = [check_variation(v, k) for k, v in enumerate(variations)]
    settings = {k: v for k, v in settings.items() if k != "method"}
    horizon, output_step = settings.pop("horizon", None), settings.pop("output_step", None)
    grid, opts = run_settings(scenario, horizon, output_step, **settings)
    return _choose(scenario, variations, controller, "compiled", workers, grid, opts, False)


def _choose(scenario, variations, controller, backend, workers, grid, opts, trajectories):
    """simulate's choice for the base scenario (:func:`.choice.choose_method`), then the
    multistep method's probe where it applies (:func:`.choice.probe_applies`; never for an
    FMU plant, which runs run by run)."""
    method, why = _auto_method(scenario, controller, grid, opts)
    if scenario.plant_fmu is None and probe_applies(
        method, backend, len(variations), trajectories, variations
    ):
        method, why = _probe_multistep(
            scenario, variations, controller, workers, grid, replace(opts, method=method), why
        )
    return method, why


def _probe_multistep(scenario, variations, controller, workers, grid, opts, why):
    """``(PROBE_METHOD, why)`` when, on ``PROBE_RUNS`` runs of the batch itself (evenly
    spaced, :func:`.choice.probe_picks`), LSODA reaches the same tolerances (all ``ok``) with
    at most ``PROBE_GAIN`` of ``opts.method``'s right-hand-side calls (Jacobians included) on
    every one (:func:`.choice.probe_verdict`); else ``(opts.method, why)`` with the
    measurement. LSODA's probe runs get a budget of that many calls, so a probe where it
    loses costs about one run of ``opts.method`` each."""
    method = opts.method
    sample = [variations[k] for k in probe_picks(len(variations))]
    ours = _compiled(scenario, sample, controller, workers, grid, opts, False)
    if any(r["status"] != "ok" for r in ours):
        return method, f"{why}; {PROBE_METHOD} not measured (a probed run is not ok with {method})"
    calls = [r["stats"]["nfev"] for r in ours]
    probe = replace(opts, method=PROBE_METHOD, max_nfev=probe_budget(calls))
    theirs = _compiled(scenario, sample, controller, workers, grid, probe, False)
    multi = [r["stats"]["nfev"] if r["status"] == "ok" else None for r in theirs]
    return probe_verdict(method, why, calls, multi)


def _auto_method(scenario: Scenario, controller, grid, opts: SolverOptions) -> tuple[str, str]:
    """The method :func:`simulate` would choose for the base scenario, and why."""
    from ..control import make_controller
    from .closed_loop import ClosedLoop

    if scenario.plant_fmu is not None:  # the explicit pair simulate takes for an FMU plant
        return explicit_choice(opts), f"FMU plant on the reference integrators, rtol {opts.rtol:g}"
    gains = resolve_gains(scenario, controller)
    return choose_method(
        ClosedLoop(scenario.plant, [make_controller(g) for g in gains]), opts, grid
    )


def _fmu_runs(scenario, variations, controller, backend, grid, opts, given, progress, trajectories):
    """A batch of an FMU-plant scenario: every variation through the continuous loop in this
    process (its own FMU instance per run, the compiled whole run unless ``backend`` is
    ``"reference"``; a failing FMU is that run's ``failed`` row)."""
    runs = _one_by_one(
        scenario, variations, controller, backend, grid, opts, progress, method_given=given
    )
    for run in runs:
        res = run["result"] if trajectories else run.pop("result")
        run["stats"].update(method=res.stats.get("method"), choice=res.stats.get("choice"))
    return runs


def _one_by_one(
    scenario, variations, controller, backend, grid, opts, progress, method_given=True
) -> list[dict]:
    require_ideal(scenario)
    base_gains = resolve_gains(scenario, controller)  # gain rule once, then fixed
    out = []
    for k, var in enumerate(variations):
        sc = apply_variation(scenario.with_gains(base_gains), var, k)
        res = run_loop(sc, grid, opts, method_given=method_given, backend=backend)
        out.append(
            {
                "run": k,
                "status": res.status,
                "message": res.message,
                "failure": res.failure,
                "stats": {key: res.stats.get(key) for key in ("nfev", "steps")},
                "subsystems": res.summary(),
                "result": res,
            }
        )
        if progress:
            print(f"batch: {k + 1}/{len(variations)} runs", file=sys.stderr)
    return out


def _compiled(scenario, variations, controller, workers, grid, opts, progress) -> list[dict]:
    try:
        from .compiled import prepare, run_batch
    except ImportError as exc:
        raise InputError(
            f"backend: 'compiled' needs Numba ({exc}); install it with "
            "pip install 'resilient-dsc[fast]' or use backend='reference'"
        ) from None

    base = resolve_gains(scenario, controller)
    prep = prepare(scenario.plant, base)
    N, R = scenario.N, len(variations)
    kinds = [type(g) for g in base]
    x0s = np.empty((R, scenario.plant.n_states))
    CPs = np.empty((R, prep.layout.cp_size))
    PHs = np.empty((R, N, 4))
    from ._fast.system import gain_array

    base_cp = gain_array(base)
    seen: dict[int, tuple[object, np.ndarray]] = {}  # id(var["gains"]) -> (it, its CP row)
    for k, var in enumerate(variations):
        over = var.get("gains")
        if over is None:
            CPs[k] = base_cp
        elif id(over) in seen:  # runs sharing one gains object (tune: a trial's profiles)
            CPs[k] = seen[id(over)][1]
        else:
            gains = variation_gains(base, var, k)
            if [type(g) for g in gains] != kinds:
                _fail(k, "gains", "a variation cannot change the controller type")
            CPs[k] = gain_array(gains)
            seen[id(over)] = (over, CPs[k])
        x0s[k] = np.concatenate([np.asarray(x, float) for x in variation_x0(scenario, var, k)])
        PHs[k] = variation_overrides(N, var, k)
    import numba

    if workers is None:
        workers = numba.get_num_threads()
    elif not 1 <= int(workers) <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"workers must be in 1..{numba.config.NUMBA_NUM_THREADS}, got {workers}")
    start = time.perf_counter()

    def done(k: int) -> None:  # from the batch's threads
        if k % CHUNK == 0 or k == R:
            print(f"batch: {k}/{R} runs ({time.perf_counter() - start:.1f} s)", file=sys.stderr)

    metrics, info = run_batch(
        prep, opts, x0s, CPs, PHs, grid, int(workers), done if progress else None
    )
    return [_run_dict(k, scenario, base, metrics[k], info[k], opts) for k in range(R)]


def _run_dict(k, scenario, gains, metrics, info, opts) -> dict:
    from .compiled import STATUS_CODES, failure_dict

    code = int(info[BI_STATUS])
    status = STATUS_CODES[code][0]
    failure = failure_dict(code, info[BI_FIDX], info[BI_FTIME], info[BI_FVAL], opts)
    message = STATUS_MESSAGES[status]
    if failure is not None:
        idx = failure.pop("index")
        sub, sig = state_name(scenario, gains, idx) if idx is not None else (None, None)
        failure = {"subsystem": sub, "signal": sig, **failure}
        where = f"subsystem {sub}, signal {sig}" if sub is not None else "the integrator"
        value = f" = {failure['value']:.4g}" if failure.get("value") is not None else ""
        message = f"{status}: {where}{value} at t = {failure['time']:.6g} s: {failure['cause']}"
    kinds = [g.kind for g in gains]
    subs = []
    for i in range(scenario.N):
        row = metrics[i]  # the columns of _fast.contract.METRIC_COLUMNS
        ub, st, iae = float(row[MET_UB]), float(row[MET_SETTLING]), float(row[MET_IAE])
        mu, pihat = float(row[MET_MAX_U]), float(row[MET_PIHAT])
        subs.append(
            {
                "subsystem": i + 1,
                "controller": kinds[i],
                "ultimate_bound": ub,
                "settling_time": None if math.isnan(st) else st,
                "iae_x1": iae,
                "max_abs_u": mu,
                "final_Pihat": None if isinstance(gains[i], DominationGains) else pihat,
            }
        )
    return {
        "run": k,
        "status": status,
        "message": message,
        "failure": failure,
        "stats": {
            "nfev": int(info[BI_NFEV]),
            "steps": int(info[BI_STEPS]),
            "rejected": int(info[BI_REJ]),
        },
        "subsystems": subs,
    }


def state_name(scenario: Scenario, gains: list[Gains], index: int) -> tuple[int, str]:
    """(1-based subsystem, signal name) of closed-loop state entry ``index`` (ClosedLoop layout)."""
    plant = scenario.plant
    off = plant.offsets
    if index < off[-1]:
        i = int(np.searchsorted(off, index, side="right"))
        return i, f"x{i}_{index - off[i - 1] + 1}"
    pos = index - off[-1]
    for i, g in enumerate(gains, 1):
        n = g.n
        if isinstance(g, ProposedGains):
            names = (
                [f"xhat{i}_{j}" for j in range(1, n + 1)]
                + [f"nubar{i}_{j}" for j in range(2, n + 1)]
                + [f"Pihat{i}"]
            )
        else:
            names = [f"xhat{i}_{j}" for j in range(1, n + 1)]
        if pos < len(names):
            return i, names[pos]
        pos -= len(names)
    raise IndexError(f"state index {index} out of range")


__all__ = ["VARIATION_KEYS", "apply_variation", "simulate_batch", "sine_sensitivity"]
