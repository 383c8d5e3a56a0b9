"""A plant given as an FMI 2.0 FMU: the scenario's ``[plant]`` table (docs/fmu-plant.md).

A plant is a source of derivatives: the expression programs of a scenario file, or an FMU
(Model Exchange: its derivatives; Co-Simulation: its ``fmi2DoStep``). Modules: :mod:`.spec`
(the table, validated against the FMU's model description), :mod:`.instance` (one loaded
FMU: ctypes calls with preallocated buffers, the FMU's log kept for messages), :mod:`.loop`
(the continuous closed loop: the FMU's derivatives + the local controllers).
"""

from __future__ import annotations

from .spec import INTERFACES, FmuPlantSpec, parse_plant, scaled_start

__all__ = ["INTERFACES", "FmuPlantSpec", "parse_plant", "scaled_start"]
