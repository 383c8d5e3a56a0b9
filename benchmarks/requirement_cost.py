"""Cost of a requirement's robustness against the runs themselves (Example 2, one process).

    PYTHONPATH=src python benchmarks/requirement_cost.py [RUNS]

Prints, for a batch of Example 2 runs (random phi_i(t) = 1 + a sin(w t + p_i), rtol 1e-6):
the compiled metrics batch (what the shorthands read), the same batch through
``robustness_batch`` with a shorthand formula (metrics fragments), the runs with their
trajectories (what a general formula needs), the numpy robustness evaluation alone per run,
and rtamt's discrete-time offline monitor on the same trajectory per run (median of repeats).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from resilient_dsc.requirements import parse_requirement, robustness_batch, shorthand
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.sim.batch import simulate_batch

GENERAL = "eventually[0:15](always(abs(x1_1) < 0.1 and abs(x2_1) < 0.1 and abs(x3_1) < 0.1))"


def _variations(R: int) -> list[dict]:
    rng = np.random.default_rng(0)
    return [
        {
            "phi_sine": {
                "amplitude": float(rng.uniform(0, 0.6)),
                "frequency": float(rng.uniform(0.5, 5)),
                "phase": [float(p) for p in rng.uniform(0, 6.28, 3)],
            }
        }
        for _ in range(R)
    ]


def _time(fn, repeats=3) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def _rtamt(text: str, res) -> float:
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    names = [n for n in ("x1_1", "x2_1", "x3_1") if n in text]
    for n in names:
        spec.declare_var(n, "float")
    spec.spec = text
    spec.set_sampling_period(float(res.t[1] - res.t[0]), "s", 0.1)
    spec.parse()
    data = {"time": res.t.tolist(), **{n: res[n].tolist() for n in names}}
    return spec.evaluate(data)[0][1]


def main(R: int = 64) -> None:
    sc = load_scenario("example2")
    var = _variations(R)
    kw = dict(rtol=1e-6, atol=1e-9, method="RK45")
    short = shorthand(sc.N, 0.05)
    general = parse_requirement(GENERAL)
    simulate_batch(sc, var[:2], **kw)  # warm the compiled engine
    robustness_batch(sc, var[:2], general, **kw)
    t_metrics = _time(lambda: simulate_batch(sc, var, **kw))
    t_short = _time(lambda: robustness_batch(sc, var, short, **kw))
    t_general = _time(lambda: robustness_batch(sc, var, general, **kw), repeats=1)
    runs = simulate_batch(sc, var[:8], return_trajectories=True, **kw)
    results = [r["result"] for r in runs]
    t_traj_run = statistics.median(r.stats["wall_s"] for r in results)
    t_eval = _time(lambda: [general.of_result(r) for r in results], repeats=5) / len(results)
    t_eval_short = _time(lambda: [short.of_result(r) for r in results], repeats=5) / len(results)
    t_rt = _time(lambda: [_rtamt(GENERAL, r) for r in results[:2]], repeats=1) / 2
    agree = max(abs(_rtamt(GENERAL, r) - general.of_result(r)) for r in results[:2])
    print(f"Example 2, {R} runs, RK45 rtol 1e-6; load average {open('/proc/loadavg').read()[:14]}")
    print(f"compiled metrics batch (shorthands, before):       {t_metrics:8.3f} s")
    print(
        f"robustness_batch, shorthand formula (fragments):   {t_short:8.3f} s "
        f"({t_short / t_metrics:.2f}x)"
    )
    print(
        f"robustness_batch, general formula (trajectories):  {t_general:8.3f} s "
        f"({t_general / t_metrics:.2f}x)"
    )
    print(f"one run with trajectory (compiled, its wall_s):    {1e3 * t_traj_run:8.2f} ms")
    print(
        f"numpy robustness of the general formula, per run:  {1e3 * t_eval:8.3f} ms "
        f"({t_eval / t_traj_run:.1%} of the run)"
    )
    print(f"numpy robustness of the shorthand on a trajectory: {1e3 * t_eval_short:8.3f} ms")
    print(
        f"rtamt offline monitor, general formula, per run:   {1e3 * t_rt:8.1f} ms "
        f"({t_rt / t_traj_run:.1f}x the run); |rtamt - numpy| = {agree:.1e}"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 64)
