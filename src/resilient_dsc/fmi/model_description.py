"""``modelDescription.xml`` (FMI 2.0) from a list of :class:`~.variables.Variable`.

Value reference of a variable = its position in the list (the model's ``r[]`` index); the
1-based ``index`` of the model structure is the same position plus one. The model structure
lists every output with its direct dependencies on states and inputs, every state derivative
with its dependencies, and the initial unknowns FMI 2.0 requires (outputs, states and
derivatives computed at initialization; dependencies omitted = on every known value).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from .c_expr import c_number
from .variables import Variable

FMI_VERSION = "2.0"

#: log categories the FMU knows (the C glue logs errors under logStatusError)
LOG_CATEGORIES = (
    ("logStatusError", "errors: bad calls, a communication step that is not a multiple of Ts"),
    ("logAll", "every message"),
)


@dataclass(frozen=True)
class FmuInfo:
    """What the description says about the FMU besides its variables."""

    model_name: str
    model_identifier: str
    guid: str
    description: str
    kind: str  #: "ModelExchange", "CoSimulation" or both ("ModelExchange+CoSimulation")
    sources: tuple[str, ...]  #: C files of sources/ to compile
    stop_time: float
    tolerance: float | None = None
    step_size: float | None = None  #: default communication step (co-simulation)
    generator: str = "resilient-dsc"


def _num(v: float) -> str:
    return c_number(v).strip("()")


def model_description_xml(info: FmuInfo, variables: list[Variable]) -> str:
    """The XML text (UTF-8, with declaration)."""
    index = {v.name: k for k, v in enumerate(variables, 1)}
    if len(index) != len(variables):
        raise ValueError("variable names must be unique")
    n_states = sum(v.derivative_of is not None for v in variables)
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": FMI_VERSION,
            "modelName": info.model_name,
            "guid": info.guid,
            "description": info.description,
            "generationTool": info.generator,
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    kind_attrs = {
        "modelIdentifier": info.model_identifier,
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false",
        "providesDirectionalDerivative": "false",
    }
    for kind_name in info.kind.split("+"):  # "ModelExchange+CoSimulation": both elements
        attrs = dict(kind_attrs)
        if kind_name == "CoSimulation":
            attrs["canHandleVariableCommunicationStepSize"] = "true"
        kind = ET.SubElement(root, kind_name, attrs)
        files = ET.SubElement(kind, "SourceFiles")
        for name in info.sources:
            ET.SubElement(files, "File", {"name": name})
    units = sorted({v.unit for v in variables if v.unit})
    if units:
        defs = ET.SubElement(root, "UnitDefinitions")
        for u in units:
            ET.SubElement(ET.SubElement(defs, "Unit", {"name": u}), "BaseUnit", {u: "1"})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    exp = {"startTime": "0.0", "stopTime": _num(info.stop_time)}
    if info.tolerance is not None:
        exp["tolerance"] = _num(info.tolerance)
    if info.step_size is not None:
        exp["stepSize"] = _num(info.step_size)
    ET.SubElement(root, "DefaultExperiment", exp)
    mv = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        attrs = {
            "name": v.name,
            "valueReference": str(vr),
            "description": v.description,
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        real = {}
        if v.unit:
            real["unit"] = v.unit
        if v.start is not None:
            real["start"] = _num(v.start)
        if v.derivative_of is not None:
            real["derivative"] = str(index[v.derivative_of])
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")

    def unknowns(tag, chosen, with_deps=True):
        if not chosen:
            return
        el = ET.SubElement(ms, tag)
        for v in chosen:
            attrs = {"index": str(index[v.name])}
            if with_deps:
                attrs["dependencies"] = " ".join(
                    str(d) for d in sorted(index[d] for d in v.depends)
                )
            ET.SubElement(el, "Unknown", attrs)

    unknowns("Outputs", [v for v in variables if v.causality == "output"])
    unknowns("Derivatives", [v for v in variables if v.derivative_of is not None])
    states = {v.derivative_of for v in variables if v.derivative_of is not None}
    initial = [
        v
        for v in variables
        if (v.causality == "output" and v.initial == "calculated")
        or ((v.name in states or v.derivative_of is not None) and v.initial == "calculated")
    ]
    unknowns("InitialUnknowns", initial, with_deps=False)
    assert n_states == len(states)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
