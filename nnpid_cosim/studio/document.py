"""The studio's diagram document: a diagram file as JSON data, checked by the file loader.

The page holds a diagram as the same tree as a diagram file (see
:mod:`nnpid_cosim.files.diagram_file`), with every value kept as its TOML literal text so that no
number passes through JavaScript::

    {"description": "...",
     "run": {"step": "0.001", "t_end": "5.0", "record": "[\\"arm.q\\"]"},
     "blocks": {"ctl": {"type": "Controller", "params": {"name": "\\"pid\\"", "seed": "100"}},
                "sub": {"type": "Subsystem", "params": {"inputs": "{ r = \\"g.u\\" }", ...},
                        "blocks": {...}, "connections": ["g.y -> h.u"]}},
     "connections": ["ref.y -> ctl.r"],
     "layout": {"ctl": [120.0, 40.0], "sub.g": [10.0, 10.0]}}

:func:`document_to_toml` checks the shape (names, keys, one TOML value per literal: a literal
is parsed and written again, so it cannot add keys) and writes the diagram file text;
:func:`check_document` loads that text with :func:`~nnpid_cosim.files.diagram_file.loads_diagram`
and checks the diagram as :meth:`Diagram.check` does, and reports every problem with the
block, the wire and the parameter it concerns. Nothing the page sends is ever executed:
it is data, built into blocks by the registered factories only.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nnpid_cosim.errors import NnpidCosimError, choice_message

from ..commands import build_missing_fmus
from ..diagram import DiagramError
from ..files.block_registry import default_registry
from ..files.diagram_file import DiagramFile, DiagramFileError, loads_diagram
from ..files.diagram_toml import _value
from .workspace import Workspace, WorkspaceError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "Checked",
    "DocumentError",
    "block_names",
    "check_document",
    "document_from_toml",
    "document_to_toml",
    "ordered_layout",
    "problem",
]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_DOC_KEYS = ("description", "run", "blocks", "connections", "layout")
_BLOCK_KEYS = ("type", "params", "blocks", "connections")
_RUN_KEYS = ("step", "t0", "t_end", "record", "mode")
_SOURCE = "<studio>"
_PREFIX = re.compile(rf"^{re.escape(_SOURCE)}(?::\d+)?: ")


class DocumentError(NnpidCosimError, ValueError):
    """The document sent by the page is malformed; ``block`` and ``param`` name the place."""

    def __init__(self, message: str, *, block: str | None = None, param: str | None = None):
        super().__init__(message)
        self.block = block
        self.param = param


def problem(
    message: str, *, block: str | None = None, wire: str | None = None, param: str | None = None
) -> dict[str, str | None]:
    """One problem as the page shows it, on its block, wire or parameter."""
    return {"message": message, "block": block, "wire": wire, "param": param}


def _literal(text: Any, where: str, block: str | None = None, param: str | None = None) -> Any:
    """The one TOML value of the literal ``text``."""
    if not isinstance(text, str):
        raise DocumentError(f"{where} must be a TOML literal (a string), got {text!r}",
                            block=block, param=param)  # fmt: skip
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError as exc:
        raise DocumentError(
            f"{where} = {text!r} is not a TOML value ({exc}); write a number (1.5), a string "
            '("rad"), true/false, a list ([1.0, 2.0]) or a table ({ a = 1 })',
            block=block, param=param,
        ) from None  # fmt: skip
    if list(parsed) != ["v"]:
        raise DocumentError(f"{where} = {text!r} must be one value", block=block, param=param)
    return parsed["v"]


def _mapping(value: Any, where: str, accepted: tuple[str, ...], block: str | None = None):
    if not isinstance(value, Mapping):
        raise DocumentError(f"{where} must be an object, got {type(value).__name__}", block=block)
    unknown = [k for k in value if k not in accepted]
    if unknown:
        raise DocumentError(
            choice_message("key", unknown[0], accepted, where=f" in {where}"), block=block
        )
    return value


def _connections(value: Any, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(c, str) for c in value):
        raise DocumentError(f'{where} must be a list of "a.y -> b.u" strings')
    return value


def _block_lines(prefix: str, table: str, blocks: Any, out: list[str]) -> None:
    if not isinstance(blocks, Mapping):
        raise DocumentError(f"blocks of {prefix[:-1] or 'the diagram'} must be an object")
    for local, spec in blocks.items():
        name = prefix + str(local)
        if not isinstance(local, str) or not _NAME.match(local):
            raise DocumentError(
                f"block name {local!r} must start with a letter or _ and hold only letters, "
                "digits, _ and -",
                block=name,
            )
        spec = _mapping(spec, f"block {name!r}", _BLOCK_KEYS, name)
        type_name = spec.get("type")
        if not isinstance(type_name, str) or not type_name:
            raise DocumentError(
                f"block {name!r} needs a type (a registered block type)", block=name
            )
        out += ["", f"[blocks.{table}{local}]", f"type = {_value(type_name)}"]
        params = spec.get("params", {})
        if not isinstance(params, Mapping):
            raise DocumentError(f"params of block {name!r} must be an object", block=name)
        for key, text in params.items():
            if not isinstance(key, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", key):
                raise DocumentError(f"block {name!r}: bad parameter name {key!r}", block=name)
            if key in ("type", "blocks"):
                raise DocumentError(f"block {name!r}: {key!r} is not a parameter", block=name)
            value = _literal(text, f"block {name!r}: parameter {key!r}", name, key)
            out.append(f"{key} = {_value(value)}")
        if "blocks" in spec or "connections" in spec:
            if type_name != "Subsystem":
                raise DocumentError(f"block {name!r}: only a Subsystem holds blocks", block=name)
            inner = _connections(spec.get("connections", []), f"connections of {name!r}")
            out.append(f"connections = {_value(inner)}")
            _block_lines(f"{name}.", f"{table}{local}.blocks.", spec.get("blocks", {}), out)


def document_to_toml(document: Any) -> str:
    """The diagram file text of ``document`` (without its layout), for the loader.

    Raises
    ------
    DocumentError
        The document's shape is wrong (what is wrong and what is accepted).
    """
    doc = _mapping(document, "the document", _DOC_KEYS)
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise DocumentError("description must be a string")
    out = [f"description = {_value(description)}"]
    out.append(f"connections = {_value(_connections(doc.get('connections', []), 'connections'))}")
    run = _mapping(doc.get("run", {}), "run", _RUN_KEYS)
    out += ["", "[run]"]
    for key, text in run.items():
        out.append(f"{key} = {_value(_literal(text, f'run {key}', param=key))}")
    _block_lines("", "", doc.get("blocks", {}), out)
    return "\n".join(out) + "\n"


def _block_document(spec: Mapping[str, Any]) -> dict[str, Any]:
    params = {k: _value(v) for k, v in spec.items() if k not in ("type", "blocks", "connections")}
    block: dict[str, Any] = {"type": spec.get("type", ""), "params": params}
    if spec.get("type") == "Subsystem" and "file" not in spec:
        block["blocks"] = {n: _block_document(s) for n, s in spec.get("blocks", {}).items()}
        block["connections"] = list(spec.get("connections", []))
    return block


def document_from_toml(text: str) -> dict[str, Any]:
    """The document of a diagram file's text (already checked by the loader)."""
    doc = tomllib.loads(text)
    layout = doc.get("layout", {})
    return {
        "description": str(doc.get("description", "")),
        "run": {k: _value(v) for k, v in doc.get("run", {}).items()},
        "blocks": {n: _block_document(s) for n, s in doc.get("blocks", {}).items()},
        "connections": list(doc.get("connections", [])),
        "layout": {
            str(n): [float(v) for v in xy]
            for n, xy in (layout.items() if isinstance(layout, Mapping) else ())
            if isinstance(xy, list)
            and len(xy) == 2
            and all(isinstance(v, (int, float)) for v in xy)
        },
    }


def block_names(blocks: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every block name of a document's blocks, inner ones dotted (``"sub.g"``)."""
    names = []
    for local, spec in blocks.items():
        names.append(prefix + local)
        if isinstance(spec, Mapping) and isinstance(spec.get("blocks"), Mapping):
            names += block_names(spec["blocks"], f"{prefix}{local}.")
    return names


def _attribute(message: str, names: list[str], wires: list[str]) -> dict[str, str | None]:
    """A checker's message placed on the wire and the block it names."""
    text = _PREFIX.sub("", message)
    wire = next((w for w in wires if f"'{w}'" in text or f"{w!r}" in text), None)
    driven = re.search(r"input '([^']+)' is driven twice: by '[^']+' and by '([^']+)'", text)
    if driven:
        wire = f"{driven.group(2)} -> {driven.group(1)}"
    block = next((n for n in sorted(names, key=len, reverse=True) if f"'{n}'" in text), None)
    if block is None:
        block = next((n for n in names if re.search(rf"'{re.escape(n)}\.", text)), None)
    param = re.search(r"parameter '(\w+)'|unknown keys? '(\w+)'|needs (\w+)[;,]", text)
    name = next((g for g in param.groups() if g), None) if param else None
    return problem(text, block=block, wire=wire, param=name)


@dataclass
class Checked:
    """The outcome of :func:`check_document`: the loaded file (None when the loader refused
    it), every problem, and the ports of each block that was built."""

    loaded: DiagramFile | None
    problems: list[dict[str, str | None]] = field(default_factory=list)
    ports: dict[str, dict[str, list[dict[str, Any]]]] = field(default_factory=dict)
    text: str = ""


def _check_paths(document: Mapping[str, Any], workspace: Workspace, base_dir: Path) -> None:
    """Refuse a file parameter (an FMU's path, a subsystem's file) outside the workspace."""

    def walk(blocks: Mapping[str, Any], prefix: str) -> None:
        for local, spec in blocks.items():
            name = prefix + local
            type_name = spec.get("type")
            keys = ["file"] if type_name in ("Subsystem", "SSP") else []
            if isinstance(type_name, str) and type_name in default_registry:
                try:
                    keys += list(default_registry.get(type_name)[1])
                except (ImportError, AttributeError):
                    pass
            for key in keys:
                if key in spec.get("params", {}):
                    value = _literal(spec["params"][key], f"block {name!r}: {key}", name, key)
                    try:
                        relative = str(
                            (base_dir / str(value)).resolve().relative_to(workspace.root)
                        )
                        workspace.resolve(relative, must_exist=False)
                    except (ValueError, WorkspaceError):
                        raise DocumentError(
                            f"block {name!r}: {key} = {value!r} is outside the workspace "
                            f"{workspace.root}; the studio reads files only inside it",
                            block=name, param=key,
                        ) from None  # fmt: skip
            if isinstance(spec.get("blocks"), Mapping):
                walk(spec["blocks"], f"{name}.")

    walk(document.get("blocks", {}), "")


def _ports(loaded: DiagramFile) -> dict[str, dict[str, list[dict[str, Any]]]]:
    from ..diagram import Subsystem

    found: dict[str, dict[str, list[dict[str, Any]]]] = {}

    def walk(blocks: Mapping[str, Any], prefix: str) -> None:
        for name, block in blocks.items():
            found[prefix + name] = {
                side: [{"name": p, "width": port.width, "unit": port.unit or ""}
                       for p, port in getattr(block, f"{side[:-1]}_ports").items()]
                for side in ("inputs", "outputs")
            }  # fmt: skip
            if isinstance(block, Subsystem):
                walk(block.inner.blocks, f"{prefix}{name}.")

    walk(loaded.diagram.blocks, "")
    return found


def check_document(document: Any, workspace: Workspace, base_dir: Path | None = None) -> Checked:
    """Load ``document`` with the diagram-file loader and check it as a run would.

    Parameters
    ----------
    document : dict
        The page's document (module docstring).
    workspace : Workspace
        Bounds the files the diagram may name.
    base_dir : Path, optional
        Folder that relative paths start from (the diagram file's folder); default the
        workspace root.

    Returns
    -------
    Checked
        With ``loaded`` None when the loader refused the document (one problem), else the
        diagram's problems (:class:`DiagramError`'s list, the end time included), each on
        its block, wire or parameter.
    """
    base_dir = workspace.root if base_dir is None else base_dir
    try:
        text = document_to_toml(document)
        _check_paths(document, workspace, base_dir)
    except DocumentError as exc:
        return Checked(None, [problem(str(exc), block=exc.block, param=exc.param)])
    names = block_names(document.get("blocks", {}))
    wires = list(document.get("connections", []))
    build_missing_fmus()  # a document may name the project's FMU before it is built
    try:
        loaded = loads_diagram(text, base_dir=base_dir, source=_SOURCE)
    except DiagramFileError as exc:
        return Checked(None, [_attribute(str(exc), names, wires)], text=text)
    checked = Checked(loaded, text=text)
    try:
        loaded.diagram.check(loaded.t_end)
    except DiagramError as exc:
        checked.problems = [_attribute(p, names, wires) for p in exc.problems]
    checked.ports = _ports(loaded)
    return checked


def ordered_layout(document: Mapping[str, Any]) -> dict[str, list[float]]:
    """The document's layout for its blocks only, in block order, rounded to 0.1 px."""
    layout = document.get("layout", {})
    if not isinstance(layout, Mapping):
        raise DocumentError("layout must be an object {block: [x, y]}")
    out = {}
    for name in block_names(document.get("blocks", {})):
        xy = layout.get(name)
        if xy is None:
            continue
        if (
            not isinstance(xy, list) or len(xy) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xy)
            or not all(abs(v) < 1e7 for v in xy)
        ):  # fmt: skip
            raise DocumentError(f"layout of {name!r} must be [x, y] in pixels, got {xy!r}",
                                block=name)  # fmt: skip
        out[name] = [round(float(v), 1) for v in xy]
    return out
