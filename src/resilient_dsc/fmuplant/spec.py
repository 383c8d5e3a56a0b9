"""The ``[plant]`` table of a scenario: a plant given as an FMI 2.0 FMU (docs/fmu-plant.md).

::

    [plant]
    fmu = "my_plant.fmu"          # relative to the scenario file
    interface = "model_exchange"  # or "co_simulation"; default: model exchange if it has it
    [plant.start]                 # optional start values of FMU variables, name = number

    [[subsystems]]
    order = 2                     # n_i: the controller's observer dimension
    input = "u1"                  # the FMU's real input that is u_i (default u{i})
    output = "x1_1"               # the FMU's real output that is x_{i,1} (default x{i}_1)
    sensitivity = "1 + 0.3*sin(t)"  # y_i = phi_i(t) * output

:func:`parse_plant` reads the table and the FMU's ``modelDescription.xml`` (FMPy's reader: the
binary is not loaded here) and refuses, one line naming the field, a missing file, a file that is
not an FMU, an FMI version or interface it does not have, no binary for this platform, and a
variable that is not there or is not a real input/output. Every fact a run needs (value
references, number of states, identifier, GUID) is kept in :class:`FmuPlantSpec`, a frozen value
that pickles to a Dask worker, which loads the FMU itself (:mod:`.instance`).
"""

from __future__ import annotations

import platform
import sys
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

INTERFACES = ("model_exchange", "co_simulation")
PLANT_KEYS = {"fmu", "interface", "start"}
#: subsystem keys of a [plant] scenario (besides controller, sensitivity and the real loop's)
SUBSYSTEM_KEYS = {"order", "input", "output"}

Fail = Callable[[str, str], None]


@dataclass(frozen=True)
class FmuPlantSpec:
    """A plant FMU as a scenario uses it (everything read from its model description).

    ``inputs[i-1]`` / ``outputs[i-1]``: the FMU variables that are ``u_i`` / ``x_{i,1}``, with
    value references ``input_vrs`` / ``output_vrs``. ``start``: the ``[plant.start]`` values
    (name, value, value reference). The initial state of a run is the FMU's own after
    initialization with those start values; ``x0_scale`` of the sweep, tuning and falsification
    axes scales the ``[plant.start]`` values (see :func:`scaled_start`).
    """

    path: str  #: absolute path of the .fmu file
    interface: str  #: "model_exchange" or "co_simulation"
    fmi_version: str
    model_identifier: str
    guid: str
    n_states: int  #: continuous states (model exchange)
    state_names: tuple[str, ...]  #: the variables the derivatives belong to, in state order
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    input_vrs: tuple[int, ...]
    output_vrs: tuple[int, ...]
    start: tuple[tuple[str, float, int], ...] = ()
    source: str = "<dict>"

    @property
    def name(self) -> str:
        return Path(self.path).name


def scaled_start(spec: FmuPlantSpec, scale: float) -> tuple[tuple[str, float, int], ...]:
    """The ``[plant.start]`` values times ``scale`` (the ``x0_scale`` axis on an FMU plant)."""
    return tuple((n, scale * v, vr) for n, v, vr in spec.start)


def fmi_platform_folder() -> str:
    """FMI 2.0 ``binaries/`` folder of this machine (``linux64``, ``darwin64``, ``win64``)."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = platform.system()
    return {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system, system) + bits


def _library_name(identifier: str) -> str:
    suffix = {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")
    return identifier + suffix


def parse_plant(
    table,
    subsystems: list[Mapping],
    *,
    source: str,
    number: Callable[[object, str], float],
    fail: Fail,
    sampled: bool,
) -> FmuPlantSpec:
    """Validate ``[plant]`` and the subsystems' ``input``/``output`` against the FMU.

    ``number(value, field)`` reads a number (constants allowed) or fails; ``sampled``: the
    scenario has a ``sample_period`` (co-simulation needs one).
    """
    if not isinstance(table, Mapping):
        fail("plant", 'must be a table ([plant] with fmu = "file.fmu")')
    for key in table:
        if key not in PLANT_KEYS:
            fail(f"plant.{key}", f"unknown field (known: {', '.join(sorted(PLANT_KEYS))})")
    raw = table.get("fmu")
    if raw is None:
        fail("plant.fmu", 'missing: the FMU file, e.g. fmu = "my_plant.fmu"')
    if not isinstance(raw, str) or not raw.strip():
        fail("plant.fmu", f"must be a file name, got {raw!r}")
    base = Path(source).parent if source and not source.startswith("<") else Path.cwd()
    try:
        path = (base / raw).resolve()
        found = path.is_file()
    except (OSError, ValueError):  # a NUL byte, a name too long for the file system
        found = False
    if not found:
        fail("plant.fmu", f"no such file: {base / raw}")
    md, names = _read_description(path, fail)
    version = str(md.fmiVersion)
    if version != "2.0":
        fail(
            "plant.fmu",
            f"{path.name} is an FMI {version} FMU; the plant must be FMI 2.0 (export it as "
            "FMI 2.0 Model Exchange or Co-Simulation)",
        )
    has = {"model_exchange": md.modelExchange, "co_simulation": md.coSimulation}
    interface = table.get("interface")
    if interface is None:
        interface = "model_exchange" if md.modelExchange is not None else "co_simulation"
    if interface not in INTERFACES:
        fail("plant.interface", f"must be one of {', '.join(INTERFACES)}, got {interface!r}")
    if has[interface] is None:
        other = next(k for k in INTERFACES if k != interface)
        fail(
            "plant.interface",
            f"{path.name} has no {interface} interface (it has {other}: interface = {other!r})",
        )
    if interface == "co_simulation" and not sampled:
        fail(
            "sample_period",
            "a co_simulation plant advances by fmi2DoStep over each sample period: give "
            'sample_period (or use interface = "model_exchange")',
        )
    if interface == "model_exchange" and md.numberOfEventIndicators:
        fail(
            "plant.interface",
            f"{path.name} has {md.numberOfEventIndicators} event indicators; state events are "
            'not handled on the model_exchange path: use interface = "co_simulation"',
        )
    ident = has[interface].modelIdentifier
    folder = fmi_platform_folder()
    lib = f"binaries/{folder}/{_library_name(ident)}"
    if lib not in names:
        have = sorted(
            {n.split("/")[1] for n in names if n.count("/") >= 2 and n[:9] == "binaries/"}
        )
        what = f"it has binaries for {', '.join(have)}" if have else "it has no binaries"
        fail(
            "plant.fmu",
            f"{path.name} has no binary for this platform ({lib}); {what} (build one from its "
            "sources with fmpy.util.compile_platform_binary, or export it for " + folder + ")",
        )
    variables = {v.name: v for v in md.modelVariables}
    inputs, outputs, in_vrs, out_vrs = [], [], [], []
    for i, s in enumerate(subsystems, 1):
        pre = f"subsystems[{i}]."
        name = s.get("input", f"u{i}")
        v = _real(variables, name, pre + "input", path.name, fail)
        if v.causality != "input":
            fail(
                pre + "input", f"{name!r} of {path.name} is not an input (causality {v.causality})"
            )
        inputs.append(name)
        in_vrs.append(int(v.valueReference))
        name = s.get("output", f"x{i}_1")
        v = _real(variables, name, pre + "output", path.name, fail)
        if v.causality != "output":
            fail(
                pre + "output",
                f"{name!r} of {path.name} is not an output (causality {v.causality}); the method "
                "measures y_i = phi_i(t) * output",
            )
        outputs.append(name)
        out_vrs.append(int(v.valueReference))
    _no_feedthrough(md, outputs, set(inputs), path.name, fail)
    start_table = table.get("start", {})
    if not isinstance(start_table, Mapping):
        fail("plant.start", "must be a table of FMU variable = number")
    start = []
    for name, value in start_table.items():
        fld = f"plant.start.{name}"
        v = _real(variables, name, fld, path.name, fail)
        settable = v.causality in ("parameter", "input") or v.initial in ("exact", "approx")
        if v.variability == "constant" or not (settable or (v.initial is None and v.start)):
            fail(
                fld,
                f"{name!r} of {path.name} has no start value to set (causality {v.causality}, "
                f"initial {v.initial or 'calculated'}, variability {v.variability})",
            )
        start.append((name, float(number(value, fld)), int(v.valueReference)))
    states = tuple(d.variable.derivative.name for d in md.derivatives if d.variable.derivative)
    return FmuPlantSpec(
        path=str(path),
        interface=interface,
        fmi_version=version,
        model_identifier=ident,
        guid=md.guid,
        n_states=int(md.numberOfContinuousStates),
        state_names=states,
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        input_vrs=tuple(in_vrs),
        output_vrs=tuple(out_vrs),
        start=tuple(start),
        source=source,
    )


def _read_description(path: Path, fail: Fail):
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        fail("plant.fmu", f"{path.name} is not an FMU (not a zip archive: {exc})")
    if "modelDescription.xml" not in names:
        fail("plant.fmu", f"{path.name} is not an FMU (no modelDescription.xml in the archive)")
    version = _fmi_version(path, fail)
    if version != "2.0":
        fail(
            "plant.fmu",
            f"{path.name} is an FMI {version} FMU; the plant must be FMI 2.0 (export it as "
            "FMI 2.0 Model Exchange or Co-Simulation)",
        )
    try:
        from fmpy import read_model_description
    except ImportError:
        fail("plant.fmu", "reading an FMU needs FMPy: pip install 'resilient-dsc[fmu]'")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - any reader failure is bad input
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        fail("plant.fmu", f"{path.name} is not a readable FMU ({text})")
    return md, names


def _fmi_version(path: Path, fail: Fail) -> str:
    """The ``fmiVersion`` of the archive's model description (read before the full parse)."""
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(path) as zf, zf.open("modelDescription.xml") as fh:
            for _, el in ET.iterparse(fh, events=("start",)):
                return str(el.get("fmiVersion", "?"))
    except (ET.ParseError, OSError, zipfile.BadZipFile) as exc:
        fail("plant.fmu", f"{path.name} is not an FMU (modelDescription.xml: {exc})")
    return "?"


def _real(variables, name, fld, fmu, fail):
    if not isinstance(name, str) or not name:
        fail(fld, f"must be the name of an FMU variable, got {name!r}")
    v = variables.get(name)
    if v is None:
        close = sorted(n for n in variables if n.lower() == name.lower() or n.endswith(name))
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        fail(fld, f"{fmu} has no variable {name!r}{hint}")
    if v.type != "Real":
        fail(fld, f"{name!r} of {fmu} is a {v.type} variable; it must be Real")
    return v


def _no_feedthrough(md, outputs: list[str], inputs: set[str], fmu: str, fail: Fail) -> None:
    """An output that depends directly on an input of the loop would be an algebraic loop."""
    for o in md.outputs:
        if o.variable.name not in outputs or o.dependencies is None:
            continue
        direct = sorted(d.name for d in o.dependencies if d.name in inputs)
        if direct:
            k = outputs.index(o.variable.name) + 1
            fail(
                f"subsystems[{k}].output",
                f"{o.variable.name!r} of {fmu} depends directly on the input {direct[0]!r} "
                "(direct feedthrough): the method needs y_i from the plant's state",
            )
