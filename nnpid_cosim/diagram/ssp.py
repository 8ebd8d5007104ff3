"""SSP 1.0 exchange: a diagram of FMUs and constants as a System Structure archive, and back.

:func:`to_ssp` writes an ``.ssp`` (a zip) holding ``SystemStructure.ssd``, every FMU under
``resources/``, and the values:

- every :class:`~nnpid_cosim.blocks.FMUBlock` is a ``Component`` (``resources/NAME.fmu``) with
  one ``Connector`` per FMU variable of its ports (``u[1]`` .. ``u[4]``, kind input/output,
  ``ssc:Real`` with its unit) and its ``parameters={...}`` as an inline ``ParameterBinding``
  (parameter connectors of the component);
- every :class:`~nnpid_cosim.blocks.Constant` is a set of system connectors of kind input,
  ``"reference.y[1]"`` .., whose values are an inline ``ParameterBinding`` of the system (an
  SSP system has no sources; a tool driving the system feeds its inputs);
- every wire is one ``Connection`` per element.

The SSD validates against the SSP 1.0 schema (``SystemStructureDescription.xsd``, bundled
with fmpy): :func:`to_ssp` checks it before it returns. :func:`from_ssp` reads an archive
written so (or any SSP 1.0 system of FMU components with Real connectors wired element by
element, input connectors of the system fed by constants) back into a
:class:`~nnpid_cosim.diagram.Diagram`; diagram files take ``type = "SSP"`` with
``file = "loop.ssp"``.
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.sax.saxutils import quoteattr

from .ssp_common import ANNOTATION, FMU_TYPE, SSPError, fmu_blocks

if TYPE_CHECKING:
    from ..blocks.fmu.archive_limits import ExtractionLimits
    from .core import Diagram

__all__ = ["SSPError", "from_ssp", "to_ssp", "validate_ssd"]

_NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
)
#: FMUBlock keywords kept in the annotation (a feedthrough override, a sample period)
_BLOCK_SETTINGS = ("direct_feedthrough", "sample_period", "instance_name")


def _elements(port: str, width: int) -> list[str]:
    return [port] if width == 1 else [f"{port}[{i}]" for i in range(1, width + 1)]


def _real(unit: str) -> str:
    return f"<ssc:Real unit={quoteattr(unit)}/>" if unit and unit != "1" else "<ssc:Real/>"


def _number(v: float) -> str:
    f = float(v)
    if not math.isfinite(f):
        raise SSPError(f"the value {f!r} cannot be written to SSP")
    return repr(f)


def _parameter_set(values: Mapping[str, float], name: str) -> str:
    rows = "".join(
        f'<ssv:Parameter name={quoteattr(k)}><ssv:Real value="{_number(v)}"/></ssv:Parameter>'
        for k, v in values.items()
    )
    return (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet version="1.0" name={quoteattr(name)}><ssv:Parameters>{rows}'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
        "</ssd:ParameterBindings>"
    )


def _units(units: set[str]) -> str:
    if not units:
        return ""
    return (
        "<ssd:Units>"
        + "".join(
            f"<ssc:Unit name={quoteattr(u)}><ssc:BaseUnit/></ssc:Unit>" for u in sorted(units)
        )
        + "</ssd:Units>"
    )


def ssd_text(
    diagram: Diagram, *, t_end: float | None = None, name: str = "diagram"
) -> tuple[str, dict[str, Path]]:
    """The SSD of ``diagram`` and the FMUs it needs (``resources/NAME.fmu`` -> file)."""
    FMUBlock, Constant = fmu_blocks()
    blocks, connections, _ = diagram.flat()
    problems = [
        f"block {n!r} ({type(b).__name__}): SSP export takes FMUBlock and Constant blocks only"
        for n, b in blocks.items()
        if not isinstance(b, (FMUBlock, Constant))
    ]
    if problems:
        raise SSPError("; ".join(problems))
    units: set[str] = set()
    system_connectors, system_values = [], {}
    components, resources = [], {}
    for n, b in blocks.items():
        if isinstance(b, Constant):
            port = b.output_ports["y"]
            for el, v in zip(_elements(f"{n}.y", port.width), b.value, strict=True):
                system_connectors.append(
                    f'<ssd:Connector name={quoteattr(el)} kind="input">{_real(port.unit)}'
                    "</ssd:Connector>"
                )
                system_values[el] = float(v)
            units.add(port.unit)
            continue
        call = b.construction
        params, settings = {}, {}
        if call is not None:
            from inspect import signature

            bound = signature(call[0]).bind(*call[1], **call[2]).arguments
            params = dict(bound.get("parameters") or {})
            settings = {k: bound[k] for k in _BLOCK_SETTINGS if bound.get(k) is not None}
        source = f"resources/{n}.fmu"
        resources[source] = Path(b.path)
        conns = []
        for kind, ports in (("input", b.input_ports), ("output", b.output_ports)):
            for p, port in ports.items():
                units.add(port.unit)
                conns += [
                    f'<ssd:Connector name={quoteattr(el)} kind="{kind}">{_real(port.unit)}'
                    "</ssd:Connector>"
                    for el in _elements(p, port.width)
                ]
        for k in params:
            conns.append(f'<ssd:Connector name={quoteattr(k)} kind="parameter"><ssc:Real/>'
                         "</ssd:Connector>")  # fmt: skip
        bindings = _parameter_set(params, f"{n} parameters") if params else ""
        annotation = ""
        if settings:
            attrs = " ".join(f"{k}={quoteattr(_attribute(v))}" for k, v in settings.items())
            annotation = (
                f'<ssd:Annotations><ssc:Annotation type="{ANNOTATION}">'
                f'<nc:FMUBlock xmlns:nc="{ANNOTATION}" {attrs}/></ssc:Annotation>'
                "</ssd:Annotations>"
            )
        components.append(
            f'<ssd:Component name={quoteattr(n)} type="{FMU_TYPE}" source={quoteattr(source)}>'
            f"<ssd:Connectors>{''.join(conns)}</ssd:Connectors>{bindings}{annotation}"
            "</ssd:Component>"
        )
    wires = []
    for c in connections:
        src, dst = blocks[c.src_block], blocks[c.dst_block]
        w = dst.input_ports[c.dst_port].width
        if isinstance(src, Constant):
            starts = [("", el) for el in _elements(f"{c.src_block}.y", w)]
        else:
            starts = [(c.src_block, el) for el in _elements(c.src_port, w)]
        for (se, sc), dc in zip(starts, _elements(c.dst_port, w), strict=True):
            start = f"startElement={quoteattr(se)} " if se else ""
            wires.append(
                f"<ssd:Connection {start}startConnector={quoteattr(sc)} "
                f"endElement={quoteattr(c.dst_block)} endConnector={quoteattr(dc)}/>"
            )
    units.discard("1")
    units.discard("")
    experiment = ""
    if t_end is not None:
        experiment = (
            f'<ssd:DefaultExperiment startTime="{_number(diagram.t0)}" '
            f'stopTime="{_number(t_end)}"/>'
        )
    sys_bindings = _parameter_set(system_values, "constants") if system_values else ""
    text = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<ssd:SystemStructureDescription {_NS} version="1.0" name={quoteattr(name)} '
        'generationTool="nnpid-cosim">'
        f"<ssd:System name={quoteattr(name)}>"
        + (
            f"<ssd:Connectors>{''.join(system_connectors)}</ssd:Connectors>"
            if system_connectors
            else ""
        )  # fmt: skip
        + sys_bindings
        + f"<ssd:Elements>{''.join(components)}</ssd:Elements>"
        + (f"<ssd:Connections>{''.join(wires)}</ssd:Connections>" if wires else "")
        + "</ssd:System>"
        + _units(units)
        + experiment
        + "</ssd:SystemStructureDescription>\n"
    )
    return text, resources


def validate_ssd(text: str | bytes) -> None:
    """Check an SSD against the SSP 1.0 schema (``SystemStructureDescription.xsd`` as
    bundled with fmpy); raise :class:`SSPError` listing the schema's complaints."""
    from fmpy.ssp import ssd as fmpy_ssd
    from lxml import etree

    root = etree.fromstring(text.encode() if isinstance(text, str) else text)
    try:
        fmpy_ssd.validate_tree(root, "SystemStructureDescription.xsd")
    except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception with the log
        raise SSPError(str(exc)) from None


def to_ssp(diagram: Diagram, path: str | Path, *, t_end: float | None = None) -> Path:
    """Write ``diagram`` (FMUBlocks and Constants) as an SSP 1.0 archive; return its path.

    Parameters
    ----------
    diagram : Diagram
        The diagram; subsystems are flattened.
    path : str or Path
        The ``.ssp`` file.
    t_end : float, optional
        Stop time of the archive's DefaultExperiment (s).

    Raises
    ------
    SSPError
        A block that is neither an FMUBlock nor a Constant (named), a non-finite value, an
        SSD the schema refuses, or ``path`` being an FMU the diagram reads (nothing is
        overwritten). The archive is written to a temporary name and renamed: complete or
        absent.
    """
    from ..analysis.atomic import atomic_path

    path = Path(path)
    text, resources = ssd_text(diagram, t_end=t_end, name=path.stem)
    validate_ssd(text)
    for name, fmu in resources.items():
        if _same_file(path, fmu):
            raise SSPError(
                f"to_ssp: {path} is the FMU of block {name[len('resources/') : -4]!r}, which "
                "the diagram reads; refusing to overwrite it (write the .ssp elsewhere)"
            )
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", text)
        for name, fmu in resources.items():
            zf.write(fmu, name)
    return path


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are one file (resolved paths, or the same inode)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def from_ssp(
    path: str | Path,
    *,
    step: float | None = None,
    extract_to: str | Path | None = None,
    limits: ExtractionLimits | None = None,
) -> Diagram:
    """Build a :class:`~nnpid_cosim.diagram.Diagram` from an SSP 1.0 archive.

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` archive. Its SSD is validated against the SSP 1.0 schema.
    step : float, optional
        Communication step (s); default :data:`nnpid_cosim.constants.STEP`.
    extract_to : str or Path, optional
        Folder for the archive's FMUs (default: a new temporary folder, removed when the
        diagram is closed with :meth:`~nnpid_cosim.diagram.Diagram.close`, collected, or
        when the process exits).
    limits : ExtractionLimits, optional
        What the archive may unpack to (default
        :data:`~nnpid_cosim.blocks.fmu.archive_limits.DEFAULT_LIMITS`: 1 GiB in total,
        ratio 200:1, an SSD of at most 50 MB).

    Returns
    -------
    Diagram
        FMUBlocks named as the components (parameters from their ParameterBindings),
        Constants for the system's input connectors (values from the system's
        ParameterBinding; 0 where none is given), and the connections grouped into ports,
        through a Gain (and an offset) where a connection has a LinearTransformation.

    Raises
    ------
    SSPError
        Before anything is written, naming the element: see
        :mod:`nnpid_cosim.diagram.ssp_import` for what is refused.
    """
    from ..blocks.fmu.archive_limits import DEFAULT_LIMITS
    from ..constants import STEP
    from .core import _BLOCK_NAME, Diagram
    from .ssp_import import import_ssp

    return import_ssp(
        path, Diagram(step=STEP if step is None else step),
        lambda name: bool(_BLOCK_NAME.match(name)), extract_to=extract_to,
        limits=DEFAULT_LIMITS if limits is None else limits,
    )  # fmt: skip


def _attribute(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(float(value)) if isinstance(value, (int, float)) else str(value)


def fmpy_inputs(diagram: Diagram) -> dict[str, Any]:
    """``input=`` for ``fmpy.ssp.simulation.simulate_ssp``: the Constants as functions of t."""
    _, Constant = fmu_blocks()
    out: dict[str, Any] = {}
    for n, b in diagram.flat()[0].items():
        if isinstance(b, Constant):
            for el, v in zip(_elements(f"{n}.y", b.value.size), b.value, strict=True):
                out[el] = (lambda value: lambda t: value)(float(v))
    return out
