"""FMPy runs the exported FMUs and they agree with the project's own runs.

* closed loop (model exchange): FMPy's CVode on the FMU against ``simulate`` on the plant
  states, both at tight tolerances, within 1e-6;
* controllers (co-simulation): every subsystem's FMU in a loop with the plant, FMPy as the
  master, against the sampled-data real loop at Ts = 1 ms, within 1e-9 on the inputs u.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")

from resilient_dsc import load_scenario, simulate  # noqa: E402
from resilient_dsc.fmi import export_fmu  # noqa: E402
from resilient_dsc.fmi import package as fmu_package  # noqa: E402
from resilient_dsc.sim.simulate import run_settings  # noqa: E402

from ._master import cosimulate, cvode_closed_loop  # noqa: E402

pytestmark = pytest.mark.skipif(
    fmu_package.find_compiler() is None, reason="no C compiler (cc, gcc, clang) on PATH"
)
USER = str(Path(__file__).resolve().parents[2] / "examples" / "coupled_oscillators.toml")
TS = 0.001
SAMPLED = dict(method="DOP853", rtol=1e-10, atol=1e-12)


def closed_loop_error(name, tmp_path, *, backend, rtol, cvode_rtol, horizon=None):
    sc = load_scenario(name)
    T = sc.horizon if horizon is None else horizon
    ref = simulate(sc, backend=backend, method="DOP853", rtol=rtol, atol=rtol * 1e-2, horizon=T)
    assert ref.status == "ok"
    path = export_fmu(sc, tmp_path).path
    names = sc.plant.state_names()
    t, got = cvode_closed_loop(str(path), T, sc.output_step, cvode_rtol, names)
    np.testing.assert_allclose(t, ref.t, rtol=0, atol=1e-12)
    return max(float(np.abs(got[n] - ref[n]).max()) for n in names)


def controller_error(name, tmp_path, horizon):
    sc = load_scenario(name)
    paths = [
        export_fmu(sc, tmp_path, subsystem=i, sample_period=TS).path for i in range(1, sc.N + 1)
    ]
    ref = simulate(
        sc, backend="reference", horizon=horizon, output_step=TS, sample_period=TS, **SAMPLED
    )
    assert ref.status == "ok"
    _, opts = run_settings(sc, horizon, TS, **SAMPLED)
    U = cosimulate(sc.plant, [str(p) for p in paths], TS, horizon, opts)
    K = U.shape[0]
    assert K == round(horizon / TS)
    want = np.column_stack([ref[f"u{i}"][:K] for i in range(1, sc.N + 1)])
    assert np.abs(want).max() > 1.0  # a non-trivial input sequence
    return float(np.abs(U - want).max())


@pytest.mark.parametrize("name", ["example2", USER])
def test_closed_loop_fmu_matches_simulate(name, tmp_path):
    err = closed_loop_error(name, tmp_path, backend="reference", rtol=1e-10, cvode_rtol=1e-10)
    assert err < 1e-6, err


@pytest.mark.slow
def test_closed_loop_fmu_matches_simulate_example1(tmp_path):
    """Example 1's first second is very fast (|u_1| ~ 500 inside sin(t + u_1^2)): at rtol
    1e-10 the reference itself is 9e-6 off its rtol 1e-12 run, so the reference runs at 1e-12
    (compiled backend: the SciPy path needs minutes) and CVode at 1e-13 (about 2-4 minutes);
    measured 6.2e-7."""
    err = closed_loop_error("example1", tmp_path, backend="compiled", rtol=1e-12, cvode_rtol=1e-13)
    assert err < 1e-6, err


@pytest.mark.parametrize("name", ["example2", USER])
def test_controller_fmus_match_the_sampled_real_loop(name, tmp_path):
    assert controller_error(name, tmp_path, horizon=0.5) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example1", "example2", USER])
def test_controller_fmus_match_the_sampled_real_loop_full_horizon(name, tmp_path):
    sc = load_scenario(name)
    assert controller_error(name, tmp_path, horizon=sc.horizon) < 1e-9
