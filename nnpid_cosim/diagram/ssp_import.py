"""SSP 1.0 import: an archive of FMU components back into a diagram, checked before anything
is written.

:func:`import_ssp` (called by :func:`nnpid_cosim.diagram.ssp.from_ssp` with an empty
diagram; this module imports neither it nor the diagram's core) refuses, with an
:class:`~nnpid_cosim.diagram.ssp.SSPError` that names the element, before a byte is
written:

- an archive over the extraction limits (total size, ratio, size of the SSD:
  :class:`~nnpid_cosim.blocks.fmu.archive_limits.ExtractionLimits`);
- a component whose name is not a block name (``../x``, ``/abs/x``: its FMU would be written
  outside the extraction folder) or is used twice; every written path is also resolved and
  must lie inside the folder;
- a component without ``source``, with a URI source (``http://``, ``file:``), or with a
  source that is not in the archive; a nested ``<System>``;
- a connection with a Boolean, Integer or Enumeration mapping transformation, and an array
  connector wired only in part (the unwired elements named).

A ``LinearTransformation`` (``y = factor * u + offset`` per element) is applied: the wire
gets a :class:`~nnpid_cosim.blocks.Gain` (and, with offsets, a
:class:`~nnpid_cosim.blocks.Sum` with a :class:`~nnpid_cosim.blocks.Constant`), named
``<dst>_<port>_transform``.

The FMUs go to ``extract_to`` or to a new temporary folder that is removed when the diagram
is closed (:meth:`Diagram.close <nnpid_cosim.diagram.Diagram.close>`), garbage-collected,
or when the process exits.
"""

from __future__ import annotations

import re
import shutil
import tempfile
import weakref
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..blocks.fmu.archive_limits import DEFAULT_LIMITS, ExtractionLimits, check_limits, path_inside
from .errors import DiagramError
from .ssp_common import ANNOTATION, FMU_TYPE, SSPError, fmu_blocks, group_elements
from .ssp_common import element_base as _base
from .ssp_common import element_index as _index

__all__ = ["SSD", "import_ssp"]

SSD = "SystemStructure.ssd"
_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
}
_URI = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_OTHER_TRANSFORMS = (
    "BooleanMappingTransformation",
    "IntegerMappingTransformation",
    "EnumerationMappingTransformation",
)


def _read_root(path: Path, zf: zipfile.ZipFile) -> Any:
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True)
    return etree.fromstring(zf.read(SSD), parser=parser)


def _open_archive(path: Path, limits: ExtractionLimits) -> tuple[Any, Any]:
    """The fmpy SSD and the raw SSD tree of ``path``, after the archive's limits."""
    from fmpy.ssp.ssd import read_ssd

    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            names = [i.filename for i in infos]
            if SSD not in names:
                raise SSPError(f"{path}: not an SSP archive: it has no {SSD} at its root")
            try:
                check_limits(str(path), infos, limits, SSD)
            except ValueError as exc:
                raise SSPError(str(exc)) from None
            root = _read_root(path, zf)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SSPError(f"{path}: not an SSP archive: it is not a zip file ({exc})") from None
    except SSPError:
        raise
    except Exception as exc:  # noqa: BLE001 - lxml's syntax errors
        raise SSPError(f"{path}: not a valid SSP 1.0 archive: {exc}") from None
    try:
        ssd = read_ssd(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
        raise SSPError(f"{path}: not a valid SSP 1.0 archive: {exc}") from None
    return ssd, root


def _check_components(
    path: Path, system: Any, members: set[str], name_ok: Callable[[str], bool]
) -> None:
    """Refuse every element that cannot be imported, before anything is written."""
    seen: set[str] = set()
    for comp in system.elements:
        name = comp.name
        if type(comp).__name__ == "System":
            raise SSPError(
                f"{path}: element {name!r} is a nested <System>; from_ssp imports one flat "
                "system of FMU components (save the inner system as its own .ssp and use it "
                'as a block of type = "SSP" in a diagram file)'
            )
        if not isinstance(name, str) or not name_ok(name) or len(name) > 200:
            raise SSPError(
                f"{path}: component name {name!r} is refused: a component becomes a block "
                "and the file <name>.fmu; use letters, digits, '_' and '-', starting with a "
                "letter or '_' (at most 200 characters); nothing was written"
            )
        if name in seen:
            raise SSPError(f"{path}: two components are named {name!r}; nothing was written")
        seen.add(name)
        if getattr(comp, "type", FMU_TYPE) not in (None, FMU_TYPE):
            raise SSPError(f"{path}: element {name!r} is not an FMU component")
        source = comp.source
        if not source:
            raise SSPError(
                f"{path}: component {name!r} has no source attribute (the FMU inside the "
                'archive, e.g. source="resources/NAME.fmu")'
            )
        if _URI.match(source) or source.startswith("//"):
            raise SSPError(
                f"{path}: component {name!r} has the source {source!r}, a URI; from_ssp reads "
                "FMUs inside the archive only (a relative path such as resources/NAME.fmu)"
            )
        if _member(source) not in members:
            shown = ", ".join(sorted(m for m in members if m.endswith(".fmu"))[:5])
            raise SSPError(
                f"{path}: component {name!r}: its source {source!r} is not in the archive "
                f"(its FMUs: {shown or 'none'})"
            )


def _member(source: str) -> str:
    return source[2:] if source.startswith("./") else source


def _values_of(element: Any) -> dict[str, float]:
    out = {}
    for binding in getattr(element, "parameterBindings", []):
        for pset in binding.parameterValues:
            for p in pset.parameters:
                out[p.name] = float(p.value)
    return out


def _folder_for(diagram: Any, extract_to: str | Path | None) -> Path:
    """``extract_to``, or a temporary folder removed with the diagram (or at exit)."""
    if extract_to is not None:
        folder = Path(extract_to)
        folder.mkdir(parents=True, exist_ok=True)
        return folder
    folder = Path(tempfile.mkdtemp(prefix="ssp-"))
    cleanup = weakref.finalize(diagram, shutil.rmtree, str(folder), ignore_errors=True)
    diagram._finalizers = [*diagram._finalizers, cleanup]
    return folder


def import_ssp(
    path: str | Path,
    diagram: Any,
    name_ok: Callable[[str], bool],
    *,
    extract_to: str | Path | None = None,
    limits: ExtractionLimits = DEFAULT_LIMITS,
) -> Any:
    """Fill the empty ``diagram`` from an SSP 1.0 archive and return it (see
    :func:`nnpid_cosim.diagram.ssp.from_ssp` for the parameters and the result);
    ``name_ok`` says whether a component name is a valid block name."""
    FMUBlock, Constant = fmu_blocks()
    path = Path(path)
    ssd, root = _open_archive(path, limits)
    system = ssd.system
    with zipfile.ZipFile(path) as zf:
        members = set(zf.namelist())
    _check_components(path, system, members, name_ok)
    transforms = _transformations(path, root)
    units, annotations = _system_units(root)
    d = diagram
    system_inputs = [c.name for c in system.connectors if c.kind == "input"]
    constants = _values_of(system)
    for base, group in group_elements(system_inputs).items():
        block, _, port = base.rpartition(".")
        if not block or port != "y":
            block = base.replace(".", "_")
        value = [constants.get(m, 0.0) for m in group]
        d.add(block, Constant(value, unit=units.get(group[0], "1")))
    folder = _folder_for(d, extract_to)
    try:
        with zipfile.ZipFile(path) as zf:
            for comp in system.elements:
                target = path_inside(folder, f"{comp.name}.fmu", f"{path}: component")
                with zf.open(_member(comp.source)) as src, target.open("wb") as dst:
                    shutil.copyfileobj(src, dst)
                params = _values_of(comp)
                extra = annotations.get(comp.name, {})
                d.add(comp.name, FMUBlock(target, parameters=params or None, **extra))
        _connect(path, d, system.connections, transforms)
        d.check()
    except DiagramError as exc:
        d.close()
        raise SSPError(f"{path}: the imported system is not a sound diagram: {exc}") from None
    except BaseException:
        d.close()  # a failed import leaves no temporary folder behind
        raise
    return d


def _transformations(path: Path, root: Any) -> list[tuple[float, float] | None]:
    """Per connection (document order): ``(factor, offset)`` of its LinearTransformation or
    None; SSPError for the other transformations, by name."""
    out: list[tuple[float, float] | None] = []
    for c in root.findall("ssd:System/ssd:Connections/ssd:Connection", namespaces=_NS):
        found = None
        for child in c:
            local = child.tag.rpartition("}")[2] if isinstance(child.tag, str) else ""
            if local in _OTHER_TRANSFORMS:
                raise SSPError(
                    f"{path}: connection {c.get('startElement') or ''}.{c.get('startConnector')}"
                    f" -> {c.get('endElement')}.{c.get('endConnector')} has a {local}; "
                    "from_ssp applies LinearTransformation only (Real signals)"
                )
            if local == "LinearTransformation":
                try:
                    found = (float(child.get("factor", 1.0)), float(child.get("offset", 0.0)))
                except ValueError:
                    raise SSPError(
                        f"{path}: connection -> {c.get('endElement')}.{c.get('endConnector')}: "
                        f"LinearTransformation factor={child.get('factor')!r} "
                        f"offset={child.get('offset')!r} are not numbers"
                    ) from None
        out.append(found)
    return out


def _connect(path: Path, d: Any, connections: list, transforms: list) -> None:
    """Group the element connections into port wires (whole ports only) and connect them,
    through the wire's LinearTransformation where it has one."""
    wires: dict[tuple[str, str, str, str], list[tuple[str, str, Any]]] = {}
    for c, t in zip(connections, transforms, strict=False):
        if c.startElement:
            sb, sp = c.startElement, _base(c.startConnector)
        else:
            base = _base(c.startConnector)
            block, _, port = base.rpartition(".")
            sb, sp = (block, "y") if block and port == "y" else (base.replace(".", "_"), "y")
        key = (sb, sp, c.endElement, _base(c.endConnector))
        wires.setdefault(key, []).append((c.startConnector, c.endConnector, t))
    for (sb, sp, db, dp), pairs in wires.items():
        for a, b, _ in pairs:
            if _index(a) != _index(b):
                raise SSPError(
                    f"{path}: connection {a} -> {db}.{b} wires different elements; only "
                    "element-wise wires of whole ports are imported"
                )
        _check_whole_port(path, d, (sb, sp, db, dp), pairs)
        pairs = sorted(pairs, key=lambda p: _index(p[1]))
        if all(t is None or t == (1.0, 0.0) for _, _, t in pairs):
            d.connect(f"{sb}.{sp}", f"{db}.{dp}")
            continue
        factors = [1.0 if t is None else t[0] for _, _, t in pairs]
        offsets = [0.0 if t is None else t[1] for _, _, t in pairs]
        _transform(d, (sb, sp, db, dp), factors, offsets)


def _check_whole_port(path: Path, d: Any, key: tuple, pairs: list) -> None:
    sb, sp, db, dp = key
    for block, port, kind, index in ((db, dp, "input", 1), (sb, sp, "output", 0)):
        found = d.blocks.get(block)
        ports = {} if found is None else found.input_ports if index else found.output_ports
        if port not in ports:
            continue  # d.connect names the missing block or port
        width = ports[port].width
        wired = sorted({_index(p[index]) for p in pairs})
        if width > 1 and wired != list(range(1, width + 1)):
            missing = [f"{port}[{i}]" for i in range(1, width + 1) if i not in wired]
            shown = ", ".join(f"{port}[{i}]" for i in wired)
            raise SSPError(
                f"{path}: the connections {sb}.{sp} -> {db}.{dp} wire only {shown} of the "
                f"{width}-wide {kind} '{block}.{port}'; not wired: {', '.join(missing)}. "
                "from_ssp imports whole ports: wire every element"
            )


def _transform(d: Any, key: tuple, factors: list[float], offsets: list[float]) -> None:
    """Wire ``sb.sp -> db.dp`` through ``y = factor * u + offset`` (per element)."""
    from ..blocks import Constant, Gain, Sum

    sb, sp, db, dp = key
    src_unit = d.blocks[sb].output_ports[sp].unit
    dst_port = d.blocks[db].input_ports[dp]
    name = f"{db}_{dp}_transform"
    d.add(name, Gain(factors, input_unit=src_unit, output_unit=dst_port.unit))
    d.connect(f"{sb}.{sp}", f"{name}.u")
    if not any(offsets):
        d.connect(f"{name}.y", f"{db}.{dp}")
        return
    d.add(f"{name}_offset", Constant(offsets, unit=dst_port.unit))
    d.add(f"{name}_sum", Sum("++", width=len(offsets), unit=dst_port.unit))
    d.connect(f"{name}.y", f"{name}_sum.u1")
    d.connect(f"{name}_offset.y", f"{name}_sum.u2")
    d.connect(f"{name}_sum.y", f"{db}.{dp}")


def _system_units(root: Any) -> tuple[dict[str, str], dict[str, dict[str, Any]]]:
    """Units of the system's own connectors (``ssc:Real unit=...``) by connector name, and
    the FMUBlock settings of this project's component annotations by component name."""
    out = {}
    for c in root.findall("ssd:System/ssd:Connectors/ssd:Connector", namespaces=_NS):
        real = c.find("ssc:Real", namespaces=_NS)
        if real is not None and real.get("unit"):
            out[c.get("name")] = real.get("unit")
    settings: dict[str, dict[str, Any]] = {}
    for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", namespaces=_NS):
        for a in comp.findall("ssd:Annotations/ssc:Annotation", namespaces=_NS):
            if a.get("type") != ANNOTATION:
                continue
            for child in a:
                for k, v in child.attrib.items():
                    if k in ("direct_feedthrough",):
                        settings.setdefault(comp.get("name"), {})[k] = v == "true"
                    elif k == "sample_period":
                        settings.setdefault(comp.get("name"), {})[k] = float(v)
                    elif k == "instance_name":
                        settings.setdefault(comp.get("name"), {})[k] = v
    return out, settings
