"""``modelDescription.xml`` of an FMI 2.0 FMU, from its :class:`ModelTable`.

FMI 2.0 rules kept here: the ``derivative`` attribute and ``<ModelStructure>`` use 1-based
variable indices; value references are unique per base type (Enumerations share the
Integer ones); a structural parameter is written as a fixed ``parameter`` (FMI 2.0 has no
structural parameters).
"""

from __future__ import annotations

from collections.abc import Iterable
from xml.sax.saxutils import quoteattr

from .table import DISPLAY_UNITS, UNITS, FmuVariable, ModelTable

__all__ = ["model_description_xml", "type_attributes", "unit_definitions", "fmt"]


def fmt(value: float | int) -> str:
    """A number as XML text (integers exactly, floats round-trip)."""
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def type_attributes(v: FmuVariable, derivative: int | None) -> list[str]:
    """The attributes FMI 2.0's type element and FMI 3.0's variable element share:
    declaredType, unit (Real), derivative (the state's index or value reference, given by
    the caller), nominal, min and max, in that order."""
    attrs = []
    if v.declared_type is not None:
        attrs.append(f"declaredType={quoteattr(v.declared_type)}")
    if v.type == "Real" and v.unit is not None:
        attrs.append(f"unit={quoteattr(v.unit)}")
    if derivative is not None:
        attrs.append(f'derivative="{derivative}"')
    if v.nominal is not None:
        attrs.append(f'nominal="{fmt(v.nominal)}"')
    if v.lower is not None:
        attrs.append(f'min="{fmt(v.lower)}"')
    if v.upper is not None:
        attrs.append(f'max="{fmt(v.upper)}"')
    return attrs


def unit_definitions(table: ModelTable, extra: tuple[str, ...] = ()) -> list[str]:
    """``<UnitDefinitions>`` with every unit the table uses and ``extra`` (FMI 2.0 and 3.0)."""
    indent = "  "
    used = sorted({v.unit for v in table.variables if v.unit is not None} | set(extra))
    lines = [f"{indent}<UnitDefinitions>"]
    for name in used:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[name].items())
        lines.append(f"{indent}  <Unit name={quoteattr(name)}>")
        lines.append(f"{indent}    <BaseUnit {exps}/>" if exps else f"{indent}    <BaseUnit/>")
        if name in DISPLAY_UNITS:
            display, factor = DISPLAY_UNITS[name]
            lines.append(f'{indent}    <DisplayUnit name="{display}" factor="{factor!r}"/>')
        lines.append(f"{indent}  </Unit>")
    lines.append(f"{indent}</UnitDefinitions>")
    return lines


def _scalar_variable(table: ModelTable, v: FmuVariable) -> list[str]:
    causality = "parameter" if v.causality == "structuralParameter" else v.causality
    attrs = [
        f"name={quoteattr(v.name)}",
        f'valueReference="{v.slot}"',
        f"description={quoteattr(v.description)}",
        f'causality="{causality}"',
        f'variability="{v.variability}"',
    ]
    if v.initial is not None:
        attrs.append(f'initial="{v.initial}"')
    derivative = table.index(v.state) if v.kind == "DERIVATIVE" else None
    type_attrs = type_attributes(v, derivative)
    if v.start is not None:
        type_attrs.append(f'start="{fmt(v.start)}"')
    return [
        f"    <!-- index {table.index(v.name)} -->",
        f"    <ScalarVariable {' '.join(attrs)}>",
        f"      <{v.type} {' '.join(type_attrs)}/>".replace(" />", "/>"),
        "    </ScalarVariable>",
    ]


def _unknown(table: ModelTable, name: str, deps: list[str] | None) -> str:
    if deps is None:
        return f'      <Unknown index="{table.index(name)}"/>'
    dep_text = " ".join(str(i) for i in sorted({table.index(d) for d in deps}))
    return f'      <Unknown index="{table.index(name)}" dependencies="{dep_text}"/>'


def _type_definitions(table: ModelTable) -> list[str]:
    if not table.enumerations:
        return []
    lines = ["  <TypeDefinitions>"]
    for name, items in table.enumerations.items():
        lines += [f"    <SimpleType name={quoteattr(name)}>", "      <Enumeration>"]
        for item, value, text in items:
            lines.append(
                f'        <Item name={quoteattr(item)} value="{value}" '
                f"description={quoteattr(text)}/>"
            )
        lines += ["      </Enumeration>", "    </SimpleType>"]
    return [*lines, "  </TypeDefinitions>", ""]


def model_description_xml(
    table: ModelTable, guid: str, source_files: Iterable[str], generation_tool: str
) -> str:
    """The complete FMI 2.0 ``modelDescription.xml``.

    Parameters
    ----------
    table : ModelTable
        The FMU's variable table.
    guid : str
        The FMU's GUID (also compiled into the binary).
    source_files : iterable of str
        C files under ``sources/`` to compile (``<SourceFiles>`` of every interface).
    generation_tool : str
        Text of the ``generationTool`` attribute.
    """
    files = [f'        <File name="{name}"/>' for name in source_files]
    caps = 'canGetAndSetFMUstate="true" canSerializeFMUstate="true"'
    if table.provides_directional_derivatives:
        caps += ' providesDirectionalDerivative="true"'
    n_indicators = 0
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{table.model_identifier}"',
        f'  guid="{guid}"',
        f"  description={quoteattr(table.description)}",
        f"  generationTool={quoteattr(generation_tool)}",
        '  variableNamingConvention="structured"',
        f'  numberOfEventIndicators="{n_indicators}">',
        "",
    ]
    if table.model_exchange:
        lines += [
            f'  <ModelExchange modelIdentifier="{table.model_identifier}" '
            f'completedIntegratorStepNotNeeded="true" {caps}>',
            "    <SourceFiles>",
            *files,
            "    </SourceFiles>",
            "  </ModelExchange>",
            "",
        ]
    variable_step = "true" if table.can_handle_variable_step else "false"
    lines += [
        f'  <CoSimulation modelIdentifier="{table.model_identifier}" '
        f'canHandleVariableCommunicationStepSize="{variable_step}" canInterpolateInputs="false" '
        f'maxOutputDerivativeOrder="0" {caps}>',
        "    <SourceFiles>",
        *files,
        "    </SourceFiles>",
        "  </CoSimulation>",
        "",
        *unit_definitions(table),
        "",
        *_type_definitions(table),
        "  <LogCategories>",
        *(
            f"    <Category name={quoteattr(n)} description={quoteattr(d)}/>"
            for n, d in table.log_categories
        ),
        "  </LogCategories>",
        "",
    ]
    start, stop, step = table.default_experiment
    lines += [
        f'  <DefaultExperiment startTime="{fmt(start)}" stopTime="{fmt(stop)}" '
        f'stepSize="{fmt(step)}"/>',
        "",
        "  <ModelVariables>",
    ]
    for v in table.variables:
        lines += _scalar_variable(table, v)
    lines += ["  </ModelVariables>", "", "  <ModelStructure>", "    <Outputs>"]
    lines += [_unknown(table, n, d) for n, d in table.output_dependencies.items()]
    lines.append("    </Outputs>")
    if table.derivative_dependencies:
        lines.append("    <Derivatives>")
        lines += [_unknown(table, n, d) for n, d in table.derivative_dependencies.items()]
        lines.append("    </Derivatives>")
    if table.initial_unknowns:
        lines.append("    <InitialUnknowns>")
        ordered = sorted(table.initial_unknowns, key=lambda item: table.index(item[0]))
        lines += [_unknown(table, n, d) for n, d in ordered]
        lines.append("    </InitialUnknowns>")
    lines += ["  </ModelStructure>", "", "</fmiModelDescription>", ""]
    return "\n".join(lines)
