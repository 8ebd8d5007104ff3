"""Diagrams as data: load a :class:`~nnpid_cosim.diagram.Diagram` from a TOML file.

A diagram file::

    description = "P control of a DC-motor position, python-control plant"
    connections = [          # top-level keys come before the first [table]
        "ref.y -> err.u1",
        "motor.y -> err.u2",
        "err.y -> kp.u",
        "kp.y -> motor.u",
    ]

    [run]
    step = 1e-3              # communication step h (s)
    t_end = 2.0              # end time (s)
    t0 = 0.0                 # optional start time (s)
    record = ["motor.y"]     # optional: signals to keep (default: every output port)

    [blocks.ref]
    type = "Step"            # a registered block type (the block's class name)
    time = 0.5               # the type's parameters, by name
    final = 1.0

Block types come from a :class:`BlockRegistry`; :data:`default_registry` knows the block
library of :mod:`nnpid_cosim.blocks` and anything registered with :func:`register_block`
(controllers and plants register themselves; their modules are imported on first use, see
:meth:`BlockRegistry.add_provider`). Parameters are checked against the factory's signature:
an unknown type, an unknown key or a missing parameter is an error that lists what is
accepted, with the file and line. Relative paths in path parameters (``FMUBlock.path``) are
relative to the diagram file.
"""

from __future__ import annotations

import importlib
import inspect
import math
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .blocks.base import Block
from .diagram import Diagram, SimulationResult
from .tomlfile import TomlLocator, keyword_parameters

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BlockRegistry",
    "DiagramFile",
    "DiagramFileError",
    "default_registry",
    "load_diagram",
    "loads_diagram",
    "register_block",
]

#: accepted top-level keys and keys of [run]
TOP_LEVEL_KEYS = ("description", "connections", "run", "blocks")
RUN_KEYS = ("step", "t_end", "t0", "record")

_ARROW = re.compile(r"^\s*(\S+)\s*->\s*(\S+)\s*$")


class DiagramFileError(ValueError):
    """A diagram file is malformed; the message starts with ``file:line:`` where known."""


@dataclass(frozen=True)
class _Registration:
    target: Callable[..., Block] | str  # a factory or "module:attribute", imported lazily
    path_parameters: tuple[str, ...] = ()


class BlockRegistry:
    """Block type names (as written in diagram files) mapped to factories.

    A factory is a block class or any callable returning a :class:`~nnpid_cosim.blocks.Block`;
    its keyword parameters are the keys a diagram file may give. A factory may be registered
    as a string ``"package.module:attribute"``, imported only when a diagram uses it.
    """

    def __init__(self) -> None:
        self._entries: dict[str, _Registration] = {}
        self._providers: list[str] = []
        self._provider_errors: dict[str, str] = {}

    def register(
        self,
        name: str,
        factory: Callable[..., Block] | str,
        *,
        path_parameters: Sequence[str] = (),
        replace: bool = False,
    ) -> None:
        """Register ``factory`` under the type name ``name``.

        Parameters
        ----------
        name : str
            Type name used in diagram files (``type = "PID"``).
        factory : callable or str
            A block class, a function returning a block, or ``"module:attribute"``.
        path_parameters : sequence of str
            Parameters holding file paths, resolved relative to the diagram file.
        replace : bool
            Allow replacing an existing registration (otherwise an error).
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"block type name must be a non-empty string, got {name!r}")
        if isinstance(factory, str):
            if ":" not in factory:
                raise ValueError(f"lazy factory must be 'module:attribute', got {factory!r}")
        elif not callable(factory):
            raise TypeError(f"factory for {name!r} must be callable, got {factory!r}")
        if name in self._entries and not replace:
            existing = self._entries[name].target
            if existing is factory or existing == factory:
                return
            raise ValueError(f"block type {name!r} is already registered (to {existing!r})")
        self._entries[name] = _Registration(factory, tuple(path_parameters))

    def add_provider(self, module: str) -> None:
        """Import ``module`` (which calls :meth:`register`) when an unknown type is looked up."""
        if module not in self._providers:
            self._providers.append(module)

    def _load_providers(self) -> None:
        for module in self._providers:
            if module in self._provider_errors or module in sys.modules:
                continue
            try:
                importlib.import_module(module)
            except Exception as exc:  # noqa: BLE001 - reported with the unknown type
                self._provider_errors[module] = f"{type(exc).__name__}: {exc}"

    def names(self) -> list[str]:
        """Every registered type name, sorted (providers are imported first)."""
        self._load_providers()
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        if name not in self._entries:
            self._load_providers()
        return name in self._entries

    def get(self, name: str) -> tuple[Callable[..., Block], tuple[str, ...]]:
        """Return ``(factory, path_parameters)`` for ``name``; KeyError listing the names."""
        if name not in self:
            hint = "".join(
                f" (provider {m} failed to import: {e})" for m, e in self._provider_errors.items()
            )
            raise KeyError(
                f"unknown block type {name!r}; accepted types: {', '.join(self.names())}{hint}"
            )
        entry = self._entries[name]
        target = entry.target
        if isinstance(target, str):
            module, attr = target.split(":", 1)
            target = getattr(importlib.import_module(module), attr)
            self._entries[name] = _Registration(target, entry.path_parameters)
        return target, entry.path_parameters


def _builtin_registry() -> BlockRegistry:
    from . import blocks

    registry = BlockRegistry()
    for cls in (
        blocks.Constant,
        blocks.Step,
        blocks.Pulse,
        blocks.TorquePulse,
        blocks.Gain,
        blocks.Sum,
        blocks.Saturation,
        blocks.UnitDelay,
        blocks.MeasurementNoise,
        blocks.Drive,
        blocks.Recorder,
        blocks.SensorDropout,
        blocks.StuckActuator,
        blocks.PayloadChange,
    ):
        registry.register(cls.__name__, cls)
    registry.register("LinearPlant", blocks.LinearPlant.from_data)
    registry.register("FMUBlock", "nnpid_cosim.blocks.fmu:FMUBlock", path_parameters=("path",))
    registry.register("ArmPlantBlock", "nnpid_cosim.blocks.arm:ArmPlantBlock")
    # the controllers (nnpid_cosim.controllers), imported on first use: by class, or
    # "Controller" with name = "pid" | "nnpid-ac" | ... for the stored configurations
    for cls_name in ("PID", "GradientNNPID", "HybridCKFNNPID", "NNPIDAC"):
        registry.register(cls_name, f"nnpid_cosim.controllers:{cls_name}")
    registry.register("Controller", "nnpid_cosim.controllers:make_controller")
    registry.add_provider("nnpid_cosim.controllers")
    return registry


#: The registry :func:`load_diagram` uses unless given another one.
default_registry: BlockRegistry = _builtin_registry()


def register_block(
    name: str,
    factory: Callable[..., Block] | str,
    *,
    path_parameters: Sequence[str] = (),
    replace: bool = False,
) -> None:
    """Register a block type in :data:`default_registry` (see :meth:`BlockRegistry.register`).

    Example: ``register_block("PID", PIDBlock)`` lets a diagram file say ``type = "PID"``.
    """
    default_registry.register(name, factory, path_parameters=path_parameters, replace=replace)


# ---------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------


@dataclass
class DiagramFile:
    """A loaded diagram file: the diagram and its run settings."""

    diagram: Diagram
    t_end: float
    record: list[str] | None = None
    description: str = ""
    source: str = "<string>"
    block_types: dict[str, str] = field(default_factory=dict)

    def run(self, t_end: float | None = None) -> SimulationResult:
        """Run the diagram to ``t_end`` (default: the file's ``[run] t_end``)."""
        return self.diagram.run(self.t_end if t_end is None else t_end, record=self.record)


class _Locator(TomlLocator):
    """The shared TOML locator (:mod:`nnpid_cosim.tomlfile`); errors are DiagramFileErrors."""

    def error(self, message: str, line: int | None = None) -> DiagramFileError:
        return DiagramFileError(f"{self.where(line)}: {message}")


def _accepted_parameters(factory: Callable[..., Any]) -> tuple[list[str], list[str], bool]:
    """Return (accepted names, required names, accepts **kwargs) of a factory."""
    return keyword_parameters(factory)


#: TOML value kinds accepted by the head of each annotation member (``float | None`` ...)
_KINDS = {
    "float": {"number"},
    "int": {"integer"},
    "bool": {"bool"},
    "str": {"string"},
    "Path": {"string"},
    "PathLike": {"string"},
    "Sequence": {"list"},
    "list": {"list"},
    "tuple": {"list"},
    "ndarray": {"list"},
    "Mapping": {"table"},
    "dict": {"table"},
    "None": set(),
}
_KIND_TEXT = {
    "number": "a number",
    "integer": "an integer",
    "bool": "true or false",
    "string": "a string",
    "list": "a list",
    "table": "a table { ... }",
}
#: Units a user may write after a number by mistake, with their factor to SI.
_UNIT_FACTORS = {
    "s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "min": 60.0,
    "rad": 1.0, "deg": math.pi / 180.0, "°": math.pi / 180.0,
    "V": 1.0, "mV": 1e-3, "kg": 1.0, "g": 1e-3, "m": 1.0, "mm": 1e-3, "cm": 1e-2,
    "N m": 1.0, "Nm": 1.0, "N.m": 1.0, "A": 1.0, "mA": 1e-3, "Hz": 1.0,
}  # fmt: skip
_NUMBER_WITH_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)\s*$")


def _annotation_kinds(annotation: Any) -> set[str] | None:
    """TOML kinds a parameter annotation accepts, or None when it cannot be told (any)."""
    if annotation is inspect.Parameter.empty:
        return None
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", "")
    if not text:
        return None
    members, depth, start = [], 0, 0
    for i, ch in enumerate(text):  # split at the top-level "|" only
        depth += ch == "["
        depth -= ch == "]"
        if ch == "|" and depth == 0:
            members.append(text[start:i])
            start = i + 1
    members.append(text[start:])
    kinds: set[str] = set()
    for member in members:
        head = member.split("[", 1)[0].strip().rsplit(".", 1)[-1]
        if head not in _KINDS:
            return None
        kinds |= _KINDS[head]
    if "number" in kinds:
        kinds.add("integer")
    return kinds


def _kind_of(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "list"
    if isinstance(value, Mapping):
        return "table"
    return type(value).__name__


def _type_problem(factory: Callable[..., Any], key: str, value: Any) -> str | None:
    """Why ``value`` does not fit the annotation of parameter ``key``, or None."""
    try:
        parameter = inspect.signature(factory).parameters.get(key)
    except (TypeError, ValueError):
        return None
    kinds = None if parameter is None else _annotation_kinds(parameter.annotation)
    if kinds is None or _kind_of(value) in kinds:
        return None
    wanted = " or ".join(_KIND_TEXT[k] for k in sorted(kinds) if k != "integer" or len(kinds) == 1)
    message = f"parameter {key!r} must be {wanted or 'left out'}, got {value!r}"
    m = _NUMBER_WITH_UNIT.match(value) if isinstance(value, str) else None
    if m and "number" in kinds:
        factor = _UNIT_FACTORS.get(m.group(2))
        si = f": write {key} = {float(m.group(1)) * factor:.12g}" if factor else ""
        message += f" (diagram files take plain numbers in SI units, without the unit{si})"
    return message


def _unknown_keys(given: Iterable[str], accepted: Sequence[str], what: str) -> str | None:
    unknown = [k for k in given if k not in accepted]
    if not unknown:
        return None
    keys = ", ".join(repr(k) for k in unknown)
    return f"unknown key{'s' if len(unknown) > 1 else ''} {keys} in {what}; accepted: " + (
        ", ".join(accepted)
    )


def _number(value: Any, name: str, loc: _Locator, line: int | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise loc.error(f"[run] {name} must be a finite number (s), got {value!r}", line)
    return float(value)


def loads_diagram(
    text: str,
    *,
    base_dir: str | Path = ".",
    source: str = "<string>",
    registry: BlockRegistry | None = None,
) -> DiagramFile:
    """Build a diagram from TOML ``text``; relative paths are taken from ``base_dir``."""
    registry = default_registry if registry is None else registry
    loc = _Locator(text, source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)  # Python >= 3.14 has it; older: in the message
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        if line is None and m:
            line = int(m.group(1))
        raise loc.error(f"TOML syntax error: {exc}", line) from None

    message = _unknown_keys(doc, TOP_LEVEL_KEYS, "the top level")
    if message:
        key = next(k for k in doc if k not in TOP_LEVEL_KEYS)
        raise loc.error(message, loc.line_of(rf"^\s*\[?\s*{re.escape(key)}\b"))

    run = doc.get("run", {})
    if not isinstance(run, Mapping):
        raise loc.error("'run' must be a table [run]", loc.line_of(r"^\s*run\s*="))
    message = _unknown_keys(run, RUN_KEYS, "[run]")
    if message:
        key = next(k for k in run if k not in RUN_KEYS)
        raise loc.error(message, loc.line_of(rf"^\s*{re.escape(key)}\s*="))
    if "t_end" not in run:
        raise loc.error("[run] needs t_end (the end time in s)", loc.line_of(r"^\s*\[\s*run"))
    step = _number(run.get("step", 1e-3), "step", loc, loc.line_of(r"^\s*step\s*="))
    t0 = _number(run.get("t0", 0.0), "t0", loc, loc.line_of(r"^\s*t0\s*="))
    t_end = _number(run["t_end"], "t_end", loc, loc.line_of(r"^\s*t_end\s*="))
    record = run.get("record")
    if record is not None and (
        not isinstance(record, list) or not all(isinstance(r, str) for r in record)
    ):
        raise loc.error(
            "[run] record must be a list of 'block.port' strings", loc.line_of(r"^\s*record")
        )
    try:
        diagram = Diagram(step=step, t0=t0)
    except ValueError as exc:
        raise loc.error(f"[run] {exc}", loc.line_of(r"^\s*\[\s*run")) from None

    blocks = doc.get("blocks", {})
    if not isinstance(blocks, Mapping) or not blocks:
        raise loc.error("the file has no blocks: add tables [blocks.NAME] with a type")
    types: dict[str, str] = {}
    for name, spec in blocks.items():
        line = loc.block_line(name)
        if not isinstance(spec, Mapping):
            raise loc.error(f"blocks.{name} must be a table [blocks.{name}]", line)
        params = dict(spec)
        type_name = params.pop("type", None)
        if not isinstance(type_name, str):
            raise loc.error(
                f'block {name!r} needs type = "..."; accepted types: '
                + ", ".join(registry.names()),
                line,
            )
        try:
            factory, path_params = registry.get(type_name)
        except KeyError as exc:
            raise loc.error(
                f"block {name!r}: {exc.args[0]}", loc.block_line(name, "type")
            ) from None
        except (ImportError, AttributeError) as exc:
            raise loc.error(
                f"block {name!r}: block type {type_name!r} is registered but cannot be imported: "
                f"{type(exc).__name__}: {exc}",
                loc.block_line(name, "type"),
            ) from exc
        accepted, required, var_kw = _accepted_parameters(factory)
        if not var_kw:
            message = _unknown_keys(params, accepted, f"block {name!r} ({type_name})")
            if message:
                key = next(k for k in params if k not in accepted)
                raise loc.error(message, loc.block_line(name, key))
        for key, value in params.items():
            problem = _type_problem(factory, key, value)
            if problem:
                raise loc.error(
                    f"block {name!r} ({type_name}): {problem}", loc.block_line(name, key)
                )
        missing = [r for r in required if r not in params]
        if missing:
            raise loc.error(
                f"block {name!r} ({type_name}) needs {', '.join(missing)}; accepted: "
                + ", ".join(accepted),
                line,
            )
        for p in path_params:
            if isinstance(params.get(p), str):
                params[p] = str((Path(base_dir) / params[p]).expanduser())
        try:
            block = factory(**params)
        except Exception as exc:  # noqa: BLE001 - any construction failure becomes a file error
            raise loc.error(
                f"block {name!r} ({type_name}): {type(exc).__name__}: {exc}", line
            ) from exc
        try:
            diagram.add(name, block)
        except (TypeError, ValueError) as exc:
            raise loc.error(str(exc), line) from None
        types[name] = type_name

    connections = doc.get("connections", [])
    if not isinstance(connections, list):
        raise loc.error(
            'connections must be a list of "a.y -> b.u" strings', loc.line_of(r"^\s*connections")
        )
    for i, text_c in enumerate(connections):
        line = loc.line_of(re.escape(str(text_c))) if isinstance(text_c, str) else None
        m = _ARROW.match(text_c) if isinstance(text_c, str) else None
        if m is None:
            raise loc.error(
                f'connection {i + 1} is {text_c!r}; write it as "block.port -> block.port"',
                line or loc.line_of(r"^\s*connections"),
            )
        try:
            diagram.connect(m.group(1), m.group(2))
        except ValueError as exc:
            raise loc.error(f"connection {text_c!r}: {exc}", line) from None

    description = doc.get("description", "")
    return DiagramFile(
        diagram=diagram,
        t_end=t_end,
        record=record,
        description=str(description),
        source=source,
        block_types=types,
    )


def load_diagram(path: str | Path, *, registry: BlockRegistry | None = None) -> DiagramFile:
    """Load a diagram file (TOML). See the module docstring for the format."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DiagramFileError(f"{path}: cannot read the diagram file: {exc.strerror}") from None
    return loads_diagram(text, base_dir=path.parent, source=str(path), registry=registry)
