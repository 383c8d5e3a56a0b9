"""python-control interop: named systems, and input_output_response agrees with simulate."""

from __future__ import annotations

import numpy as np
import pytest

from resilient_dsc import simulate
from resilient_dsc.errors import InputError

ct = pytest.importorskip("control", reason="python-control is the optional extra 'control'")

from resilient_dsc.interop import initial_state, interconnect_closed_loop, to_control  # noqa: E402


def scenario_with(**top):
    """example2 with top-level keys / ``sub{i}`` subsystem keys added."""
    import tomllib
    from importlib import resources

    from resilient_dsc.scenarios.schema import scenario_from_dict

    text = resources.files("resilient_dsc.scenarios").joinpath("data/example2.toml").read_text()
    data = tomllib.loads(text)
    for key, value in top.items():
        if key.startswith("sub") and key[3:].isdigit():
            data["subsystems"][int(key[3:]) - 1].update(value)
        else:
            data[key] = value
    return scenario_from_dict(data, source="example2+test")


def _response(scenario, T, rtol=1e-10, atol=1e-12, controller=None):
    sys = interconnect_closed_loop(scenario, controller)
    t = np.round(np.arange(int(round(T / 0.01)) + 1) * 0.01, 12)
    resp = ct.input_output_response(
        sys,
        t,
        0,
        initial_state(scenario, controller),
        solve_ivp_method="DOP853",
        solve_ivp_kwargs={"rtol": rtol, "atol": atol},
        return_states=True,
    )
    return sys, resp


def test_systems_have_named_signals():
    plant, ctrls = to_control("example2")
    assert isinstance(plant, ct.NonlinearIOSystem)
    assert plant.input_labels == ["u1", "u2", "u3"] and plant.output_labels == ["y1", "y2", "y3"]
    assert plant.state_labels == ["x1_1", "x1_2", "x2_1", "x2_2", "x3_1", "x3_2"]
    for i, c in enumerate(ctrls, 1):
        assert isinstance(c, ct.NonlinearIOSystem)
        assert c.input_labels == [f"y{i}"] and c.output_labels == [f"u{i}"]  # sees only y_i
        assert c.state_labels == [f"xhat{i}_1", f"xhat{i}_2", f"nubar{i}_2", f"Pihat{i}"]


def test_input_output_response_agrees_with_simulate_on_example2():
    T = 3.0
    sys, resp = _response("example2", T)  # python-control at rtol 1e-10 ...
    ref = simulate(
        "example2", backend="reference", horizon=T
    )  # ... our reference path at its own defaults
    assert resp.states.shape == (18, ref.t.size)
    for k, label in enumerate(sys.state_labels):
        name = label.split("_", 1)[1]
        np.testing.assert_allclose(resp.states[k], ref[name], atol=1e-6, rtol=0, err_msg=name)
    for k, label in enumerate(sys.output_labels):
        np.testing.assert_allclose(resp.outputs[k], ref[label], atol=1e-6, rtol=0, err_msg=label)


def test_saturation_and_faults_are_exported_too():
    sc = scenario_with(
        actuator={"u_max": 5.0},
        sub1={"fault": {"type": "ramp", "time": 0.2, "rate": 0.5, "floor": 0.6}},
    )
    sys, resp = _response(sc, 1.0)
    ref = simulate(sc, backend="reference", horizon=1.0)
    u_cmd = resp.outputs[3]  # the controller's output; the plant applies sat(u) (docstring)
    assert np.abs(u_cmd).max() > 5.0
    np.testing.assert_allclose(u_cmd, ref["ucmd1"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(np.clip(u_cmd, -5, 5), ref["u1"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(resp.outputs[0], ref["y1"], atol=1e-6, rtol=0)


def test_sampled_scenarios_are_refused_with_a_reason():
    with pytest.raises(InputError, match="continuous-time loop"):
        to_control(scenario_with(sample_period=0.001))
