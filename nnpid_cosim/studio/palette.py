"""The block palette: every registered block type, grouped, with its help and parameters.

The palette is read from the block registry of the diagram files
(:data:`nnpid_cosim.files.block_registry.default_registry`) each time it is asked for, so a block
type registered by any module shows up without a change here. A type's group is the module
of :mod:`nnpid_cosim.blocks` it lives in (``sources``, ``signal``, ``faults``, ...), labelled
with the first words of that module's docstring, as the package docstring groups them; the
types built by the loader itself (``Subsystem``, ``SSP``) form the group ``structure``.

A type's help is its docstring: the summary, the ``Ports`` section and the ``States`` /
``Maths`` text. Each parameter comes with its default (as the TOML literal a diagram file
holds), its annotation, its description from the numpydoc ``Parameters`` section, and the
unit and range read from that description (``(s)``, ``> 0``, ``in [0, 1]``) where it says them.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable
from typing import Any

from ..files.block_registry import BlockRegistry, default_registry
from ..files.diagram_toml import _Unwritable, _value

__all__ = ["block_parameters", "controller_parameters", "palette"]

_UNITS = (
    "s", "ms", "rad", "deg", "rad/s", "rad/s^2", "V", "A", "N m", "kg", "kg m^2", "m", "Hz",
    "1/s", "N m s/rad", "Ohm", "H",
)  # fmt: skip
_UNIT = re.compile(
    r"\((" + "|".join(re.escape(u) for u in sorted(_UNITS, key=len)[::-1]) + r")[),;]"
)
_RANGE = re.compile(
    r"(?:(?<![\w.])(?:>=|<=|>|<|≥|≤)\s*-?[\d.]+(?:e-?\d+)?)|(?:in [\[(]\s*-?[\d.][^\])]*[\])])"
)
_SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}\s*$", re.MULTILINE)


def _sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of ``doc`` by title; the text before the first as ``""``."""
    parts = _SECTION.split(doc)
    sections = {"": parts[0].strip()}
    for title, body in zip(parts[1::2], parts[2::2], strict=False):
        sections[title.strip()] = body.strip("\n")
    return sections


def _parameter_text(section: str) -> dict[str, tuple[str, str]]:
    """``{name: (type text, description)}`` of a numpydoc Parameters section."""
    found: dict[str, tuple[str, str]] = {}
    names: list[str] = []
    kind = ""
    lines: list[str] = []

    def flush() -> None:
        for n in names:
            found[n] = (kind, " ".join(" ".join(lines).split()))

    for line in section.splitlines():
        if line and not line.startswith(" "):
            flush()
            head, _, kind = line.partition(" : ")
            names = [n.strip() for n in head.split(",") if n.strip()]
            kind, lines = kind.strip(), []
        else:
            lines.append(line.strip())
    flush()
    return found


def _literal(value: Any) -> str | None:
    """The TOML literal of a default value, or None when a file cannot hold it."""
    if value is inspect.Parameter.empty:
        return None
    try:
        return _value(value)
    except _Unwritable:
        return None


def _documented_class(factory: Callable[..., Any]) -> Any:
    """The class whose docstring documents a factory (``LinearPlant.from_data``: the class)."""
    owner = getattr(factory, "__self__", None)
    return owner if isinstance(owner, type) else factory


def block_parameters(
    factory: Callable[..., Any],
    signed: Callable[..., Any] | None = None,
    documented: tuple[Any, ...] = (),
) -> list[dict[str, Any]]:
    """The parameters of a block factory, for the parameter form.

    Parameters
    ----------
    factory : callable
        The registered factory (its docstring describes the parameters).
    signed : callable, optional
        A stand-in whose signature lists the accepted keys (``Controller``'s settings);
        default: ``factory``'s own signature.
    documented : tuple
        More objects whose numpydoc ``Parameters`` describe them (a controller's class).

    Returns
    -------
    list of dict
        ``{"name", "required", "default", "annotation", "description", "unit", "range"}``
        per keyword parameter; ``default`` is a TOML literal or None.
    """
    try:
        signature = inspect.signature(signed or factory)
    except (TypeError, ValueError):
        return []
    texts: dict[str, tuple[str, str]] = {}
    for source in (*documented, factory, _documented_class(factory)):
        doc = inspect.getdoc(source) or ""
        for name, text in _parameter_text(_sections(doc).get("Parameters", "")).items():
            texts.setdefault(name, text)
    params = []
    for name, p in signature.parameters.items():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or name == "self":
            continue
        kind, description = texts.get(name, ("", ""))
        unit = _UNIT.search(description)
        annotation = p.annotation if isinstance(p.annotation, str) else ""
        if not annotation and p.annotation is not p.empty:
            annotation = getattr(p.annotation, "__name__", str(p.annotation))
        params.append(
            {
                "name": name,
                "required": p.default is p.empty,
                "default": _literal(p.default),
                "annotation": kind or annotation,
                "description": description,
                "unit": unit.group(1) if unit else "",
                "range": ", ".join(_RANGE.findall(description)),
            }
        )
    return params


def controller_parameters(registry: BlockRegistry, name: str) -> list[dict[str, Any]]:
    """The parameters of ``type = "Controller"`` with ``name = name``: ``name``, ``seed`` and
    the settings of that controller, described by its class's docstring.

    Raises
    ------
    ValueError, KeyError
        ``name`` is not a registered controller (the message lists them).
    """
    from ..controllers import CONTROLLERS

    factory, _ = registry.get("Controller")
    signed = registry.signature_for("Controller", {"name": name})
    return block_parameters(factory, signed, (CONTROLLERS[name][0],))


def _help(factory: Callable[..., Any]) -> dict[str, str]:
    """The summary, Ports and States/Maths text of a block type's docstring."""
    doc = inspect.getdoc(_documented_class(factory)) or inspect.getdoc(factory) or ""
    sections = _sections(doc)
    intro = sections.get("", "")
    ports = sections.get("Ports", "")
    states = ""
    for text in (ports, *sections.values()):
        m = re.search(r"^States\b.*?(?=\n\n|\Z)", text, re.MULTILINE | re.DOTALL)
        if m:
            states = " ".join(m.group(0).split())
            break
    ports = ports.split("\n\n", 1)[0] if states and "States" in ports else ports
    return {
        "summary": intro.split("\n\n", 1)[0].replace("\n", " "),
        "ports": ports.strip(),
        "states_maths": states,
        "doc": doc,
    }


def _group(factory: Callable[..., Any]) -> tuple[str, str]:
    """``(group key, label)`` of a factory from its module inside nnpid_cosim.blocks."""
    module = getattr(_documented_class(factory), "__module__", "") or ""
    if not module.startswith("nnpid_cosim.blocks."):
        return "structure", "Structure: subsystems and SSP archives"
    key = module.split(".")[2]
    doc = (importlib.import_module(f"nnpid_cosim.blocks.{key}").__doc__ or key).strip()
    return key, doc.splitlines()[0].split(":")[0].rstrip(".").replace("``", "")


def palette(registry: BlockRegistry | None = None) -> dict[str, Any]:
    """Every registered block type, grouped, with help and parameters.

    Returns
    -------
    dict
        ``{"groups": [{"key", "label", "types": [name, ...]}], "types": {name: {"group",
        "help", "parameters", "error"}}, "controllers": [registered controller names]}``;
        a type whose factory cannot be imported is listed with ``error`` set.
    """
    registry = default_registry if registry is None else registry
    types: dict[str, dict[str, Any]] = {}
    groups: dict[str, dict[str, Any]] = {}
    for name in registry.names():
        try:
            factory, _ = registry.get(name)
        except (ImportError, AttributeError) as exc:
            types[name] = {"group": "unavailable", "help": {}, "parameters": [], "error": str(exc)}
            groups.setdefault("unavailable", {"key": "unavailable", "label": "Unavailable",
                                              "types": []})["types"].append(name)  # fmt: skip
            continue
        key, label = _group(factory)
        if name == "Controller":
            parameters = controller_parameters(registry, "pid")
        else:
            parameters = block_parameters(factory)
        types[name] = {
            "group": key,
            "help": _help(factory),
            "parameters": parameters,
            "error": "",
        }
        groups.setdefault(key, {"key": key, "label": label, "types": []})["types"].append(name)
    from ..controllers import CONTROLLERS

    return {"groups": list(groups.values()), "types": types, "controllers": list(CONTROLLERS)}
