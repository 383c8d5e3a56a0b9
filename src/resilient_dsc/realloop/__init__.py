"""Into the real loop: sampled-data controllers, sensors, actuators and sensitivity faults.

See the README section "Into the real loop". Public pieces: :class:`SampledController`
(``step(t, y_i) -> u_i``),
:func:`simulate_realloop` (dispatched to by :func:`resilient_dsc.sim.simulate`), the device
models and the faults with their A3 bounds (:func:`fault_bounds`).
"""

from __future__ import annotations

from .devices import ActuatorModel, NoiseModel, SensorModel
from .faults import (
    FAULTS,
    DropoutFault,
    Fault,
    RampFault,
    SensitivityBounds,
    StepFault,
    base_bounds,
    fault_bounds,
)
from .loop import DeviceClosedLoop, integrate_sampled, sample_times
from .options import RealLoopSpec, parse_realloop, realloop_spec
from .sampled import SampledController, rk4_step
from .simulate import simulate_realloop

__all__ = [
    "FAULTS",
    "ActuatorModel",
    "DeviceClosedLoop",
    "DropoutFault",
    "Fault",
    "NoiseModel",
    "RampFault",
    "RealLoopSpec",
    "SampledController",
    "SensitivityBounds",
    "SensorModel",
    "StepFault",
    "base_bounds",
    "fault_bounds",
    "integrate_sampled",
    "parse_realloop",
    "realloop_spec",
    "rk4_step",
    "sample_times",
    "simulate_realloop",
]
