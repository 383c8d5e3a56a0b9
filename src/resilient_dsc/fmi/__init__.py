"""FMI 2.0 export (``resilient-dsc export-fmu``): the closed loop as a Model Exchange FMU, a
subsystem's sampled-data controller as a Co-Simulation FMU (docs/fmu.md).

Modules: :mod:`.c_expr` (C from the safe expression trees), :mod:`.variables` (the FMU's
variables and parameters), :mod:`.model_description` (``modelDescription.xml``),
:mod:`.closed_loop` and :mod:`.controller` (the two models' C), :mod:`.package` (sources,
compiled binary, the zip). The law's C is the one of :mod:`resilient_dsc.export_c`.
"""

from __future__ import annotations

import hashlib
import re
import uuid
from pathlib import Path

from .._version import __version__
from .closed_loop import ModelSource, closed_loop_model
from .controller import STEP_TOLERANCE, controller_model
from .model_description import FmuInfo, model_description_xml
from .package import STATIC_SOURCES, BuildResult, static_source, write_fmu
from .plant import BOTH_KINDS, plant_model

FMI_VERSIONS = ("2",)  #: supported (FMI 3.0 is not generated: see docs/fmu.md)
_GUID_PLACEHOLDER = "@GUID@"


def model_identifier(name: str) -> str:
    """A C identifier from a scenario name (``coupled-oscillators`` -> ``coupled_oscillators``)."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name.strip()) or "model"
    return ident if not ident[0].isdigit() else "m_" + ident


def export_fmu(
    scenario,
    out_dir: str | Path,
    *,
    subsystem: int | None = None,
    controller: str | None = None,
    sample_period: float | None = None,
    fmi_version: str | int = "2",
    binary: bool = True,
    plant: bool = False,
) -> BuildResult:
    """Write an FMU of ``scenario`` into ``out_dir`` and return what was written.

    Without ``subsystem``: the closed loop (plant (1) and every continuous-time controller) as
    a Model Exchange FMU ``<name>.fmu``. With ``subsystem = i``: subsystem i's sampled-data
    controller (input ``y{i}``, output ``u{i}``) as a Co-Simulation FMU
    ``<name>_controller<i>.fmu`` sampled at ``sample_period`` (explicit, else the scenario's,
    else 1 ms), exactly as :class:`resilient_dsc.realloop.SampledController` samples.

    Parameters
    ----------
    scenario : Scenario or str or Path
        A scenario, a shipped name or a ``.toml`` path.
    controller : {"proposed", "nonadaptive", "domination"}, optional
        Override every subsystem's controller (domination ``L`` by the gain rule).
    fmi_version : "2"
        FMI 2.0 (the only version generated).
    plant : bool
        Write the plant (1) alone instead, ``<name>_plant.fmu``: inputs ``u{i}``, outputs
        ``x{i}_{j}`` with start values from ``x0``, Model Exchange and Co-Simulation in one FMU
        (:mod:`.plant`; docs/fmu-plant.md). Not with ``subsystem`` or ``controller``.
    binary : bool
        Compile ``binaries/<platform>/`` when a C compiler is found (default); the FMU always
        carries ``sources/``. ``result.note`` says why there is no binary.

    Raises
    ------
    InputError
        No such subsystem, an unsupported FMI version, a controller the FMU cannot carry.
    """
    from ..errors import InputError
    from ..export_c import DEFAULT_SAMPLE_PERIOD
    from ..realloop.options import realloop_spec
    from ..realloop.simulate import ideal_scenario
    from ..scenarios import Scenario, load_scenario
    from ..sim.simulate import resolve_gains

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if str(fmi_version) not in FMI_VERSIONS:
        raise InputError(
            f"{scenario.source}: fmi_version: FMI {fmi_version} is not generated; use 2 "
            "(FMI 2.0, read by FMPy, Simulink, OpenModelica, Dymola)"
        )
    if subsystem is not None and not (isinstance(subsystem, int) and 1 <= subsystem <= scenario.N):
        raise InputError(
            f"{scenario.source}: subsystem: {subsystem} is not a subsystem (1..{scenario.N})"
        )
    if subsystem is None and not plant and getattr(scenario, "plant_fmu", None) is not None:
        raise InputError(
            f"{scenario.source}: plant: the plant is the FMU {scenario.plant_fmu.name}; the "
            "closed-loop FMU needs it as psi expressions (export a controller with --subsystem "
            "i and connect it to your FMU)"
        )
    if plant:
        return _export_plant(scenario, out_dir, subsystem, controller, binary, __version__)
    gains = resolve_gains(ideal_scenario(scenario), controller)
    ident = model_identifier(scenario.name)
    try:
        if subsystem is None:
            model = closed_loop_model(scenario, gains, _GUID_PLACEHOLDER)
            kind, stop, step, tol = "ModelExchange", scenario.horizon, None, _tolerance(scenario)
            text = f"closed loop of scenario {scenario.name!r}: plant (1) and local controllers"
        else:
            Ts = sample_period
            if Ts is None:
                Ts = realloop_spec(scenario).sample_period or DEFAULT_SAMPLE_PERIOD
            Ts = float(Ts)
            model = controller_model(
                scenario, gains[subsystem - 1], subsystem, Ts, _GUID_PLACEHOLDER
            )
            ident = f"{ident}_controller{subsystem}"
            kind, stop, step, tol = "CoSimulation", scenario.horizon, Ts, None
            text = (
                f"sampled-data controller of subsystem {subsystem} of scenario "
                f"{scenario.name!r} ({gains[subsystem - 1].kind}, Ts = {Ts:g} s)"
            )
    except ValueError as exc:  # a gain C cannot carry (non-finite)
        raise InputError(f"{scenario.source}: controller: {exc}") from None
    return _package(model, ident, text, kind, stop, tol, step, out_dir, binary, __version__)


def _package(model, ident, text, kind, stop, tol, step, out_dir, binary, version) -> BuildResult:
    """GUID, modelDescription.xml, sources and binary of ``model``: the FMU file."""
    sources = {"model.h": model.header, "model.c": model.source}
    sources.update({name: static_source(name) for name in STATIC_SOURCES})
    guid = _guid(model, sources)
    sources["model.h"] = model.header.replace(_GUID_PLACEHOLDER, guid)
    info = FmuInfo(
        model_name=ident,
        model_identifier=ident,
        guid=guid,
        description=text,
        kind=kind,
        sources=tuple(sorted(n for n in sources if n.endswith(".c"))),
        stop_time=float(stop),
        tolerance=tol,
        step_size=step,
        generator=f"resilient-dsc {version}",
    )
    xml = model_description_xml(info, list(model.variables))
    out = Path(out_dir)
    return write_fmu(out / f"{ident}.fmu", ident, xml, sources, binary=binary)


def _export_plant(scenario, out_dir, subsystem, controller, binary, version) -> BuildResult:
    """``<name>_plant.fmu``: the plant (1) alone (:func:`.plant.plant_model`)."""
    from ..errors import InputError
    from ..export_c import DEFAULT_SAMPLE_PERIOD
    from ..realloop.options import realloop_spec

    if subsystem is not None or controller is not None:
        which = "--subsystem" if subsystem is not None else "--controller"
        raise InputError(
            f"{scenario.source}: {which.lstrip('-')}: --plant writes the plant alone; "
            f"{which} does not apply"
        )
    if getattr(scenario, "plant_fmu", None) is not None:
        raise InputError(
            f"{scenario.source}: plant: the plant is an FMU already "
            f"({scenario.plant_fmu.path}); --plant needs a plant written as psi expressions"
        )
    try:
        model = plant_model(scenario, _GUID_PLACEHOLDER)
    except ValueError as exc:  # an expression C cannot carry
        raise InputError(f"{scenario.source}: psi: {exc}") from None
    Ts = realloop_spec(scenario).sample_period or DEFAULT_SAMPLE_PERIOD
    text = f"plant (1) of scenario {scenario.name!r}: inputs u_i, outputs x_i,j"
    ident = f"{model_identifier(scenario.name)}_plant"
    return _package(
        model,
        ident,
        text,
        BOTH_KINDS,
        scenario.horizon,
        _tolerance(scenario),
        float(Ts),
        out_dir,
        binary,
        version,
    )


def _tolerance(scenario) -> float:
    return float(dict(scenario.solver).get("rtol", 1e-8))


def _guid(model: ModelSource, sources: dict[str, str]) -> str:
    h = hashlib.sha256()
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name].encode() + b"\0")
    h.update(repr(model.variables).encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


__all__ = ["FMI_VERSIONS", "STEP_TOLERANCE", "BuildResult", "export_fmu", "model_identifier"]
