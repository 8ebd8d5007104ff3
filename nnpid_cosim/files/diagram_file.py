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
    mode = "auto"            # optional: "auto" (default: accelerated when it can), "normal"
                             # or "accelerated" (one C loop)

    [blocks.ref]
    type = "Step"            # a registered block type (the block's class name)
    time = 0.5               # the type's parameters, by name
    final = 1.0

An optional ``[fmu]`` table (``inputs = [...]``, ``outputs = [...]``) declares the boundary
ports of the diagram exported as one FMU (``nnpid-cosim build-fmu DIAGRAM.toml``; see
:mod:`nnpid_cosim.files.fmu_table`); the runners ignore it.

Block types come from a :class:`BlockRegistry`; :data:`default_registry` knows the block
library of :mod:`nnpid_cosim.blocks` and anything registered with :func:`register_block`
(controllers and plants register themselves; their modules are imported on first use, see
:meth:`BlockRegistry.add_provider`). Parameters are checked against the factory's signature:
an unknown type, an unknown key or a missing parameter is an error that lists what is
accepted, with the file and line. Relative paths in path parameters (``FMUBlock.path``) are
relative to the diagram file.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nnpid_cosim.constants import RUN_MODES as _RUN_MODES
from nnpid_cosim.constants import STEP
from nnpid_cosim.diagram import Diagram, SimulationResult, Subsystem
from nnpid_cosim.errors import NnpidCosimError, accepted_text, check_run_mode
from nnpid_cosim.files.block_registry import BlockRegistry, default_registry, register_block
from nnpid_cosim.files.fmu_table import FmuPorts, parse_fmu_table
from nnpid_cosim.files.include_guard import (
    MAX_DEPTH,
    IncludeError,
    check_inline_depth,
    including,
)
from nnpid_cosim.files.tomlfile import TomlLocator, keyword_parameters
from nnpid_cosim.files.value_checks import path_from_file, type_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BlockRegistry",
    "DiagramFile",
    "DiagramFileError",
    "RUN_MODES",
    "default_registry",
    "load_diagram",
    "loads_diagram",
    "register_block",
]

#: accepted top-level keys and keys of [run]; ``[layout]`` (the studio's block positions,
#: ``name = [x, y]``) is accepted and ignored by the runners; ``[fmu]`` declares the
#: boundary ports of the diagram's FMU (:mod:`nnpid_cosim.files.fmu_table`)
TOP_LEVEL_KEYS = ("description", "connections", "run", "blocks", "layout", "fmu")
RUN_KEYS = ("step", "t_end", "t0", "record", "mode")
#: accepted values of ``[run] mode`` (:meth:`Diagram.run`'s modes)
RUN_MODES = _RUN_MODES

_ARROW = re.compile(r"^\s*(\S+)\s*->\s*(\S+)\s*$")


class DiagramFileError(NnpidCosimError, ValueError):
    """A diagram file is malformed; the message starts with ``file:line:`` where known."""


# ---------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------


@dataclass
class DiagramFile:
    """A loaded diagram file: the diagram and its run settings (``mode``: ``[run] mode``;
    ``fmu``: the ``[fmu]`` boundary ports, :class:`~nnpid_cosim.files.fmu_table.FmuPorts`)."""

    diagram: Diagram
    t_end: float
    record: list[str] | None = None
    description: str = ""
    source: str = "<string>"
    block_types: dict[str, str] = field(default_factory=dict)
    mode: str = "auto"
    fmu: FmuPorts = field(default_factory=FmuPorts)

    def run(self, t_end: float | None = None, mode: str | None = None) -> SimulationResult:
        """Run the diagram to ``t_end`` (s; default: the file's ``[run] t_end``) in ``mode``
        (default: the file's ``[run] mode``, else ``"auto"``; see :meth:`Diagram.run`)."""
        return self.diagram.run(
            self.t_end if t_end is None else t_end,
            record=self.record,
            mode=self.mode if mode is None else mode,
        )


class _Locator(TomlLocator):
    """The shared TOML locator (:mod:`nnpid_cosim.files.tomlfile`); errors are DiagramFileErrors."""

    def error(self, message: str, line: int | None = None) -> DiagramFileError:
        return DiagramFileError(f"{self.where(line)}: {message}")


def _accepted_parameters(factory: Callable[..., Any]) -> tuple[list[str], list[str], bool]:
    """Return (accepted names, required names, accepts **kwargs) of a factory."""
    return keyword_parameters(factory)


def _unknown_keys(given: Iterable[str], accepted: Sequence[str], what: str) -> str | None:
    unknown = [k for k in given if k not in accepted]
    if not unknown:
        return None
    keys = ", ".join(repr(k) for k in unknown)
    return f"unknown key{'s' if len(unknown) > 1 else ''} {keys} in {what}; " + accepted_text(
        accepted
    )


def _number(value: Any, name: str, loc: _Locator, line: int | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise loc.error(f"[run] {name} must be a finite number (s), got {value!r}", line)
    return float(value)


def _parse(text: str, loc: _Locator) -> dict[str, Any]:
    """The TOML document, its top-level keys checked."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)  # Python >= 3.14 has it; older: in the message
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        if line is None and m:
            line = int(m.group(1))
        raise loc.error(f"TOML syntax error: {exc}", line) from None
    except RecursionError:
        raise loc.error(
            "the file nests tables or arrays too deeply for the TOML parser; subsystems nest "
            f"at most {MAX_DEPTH} levels"
        ) from None
    message = _unknown_keys(doc, TOP_LEVEL_KEYS, "the top level")
    if message:
        key = next(k for k in doc if k not in TOP_LEVEL_KEYS)
        raise loc.error(message, loc.line_of(rf"^\s*\[?\s*{re.escape(key)}\b"))
    return doc


def _build_into(
    diagram: Diagram,
    blocks: Any,
    connections: Any,
    loc: _Locator,
    registry: BlockRegistry,
    base_dir: str | Path,
    prefix: str = "",
) -> dict[str, str]:
    """Add the blocks of a ``blocks`` table and the ``connections`` to ``diagram``; return
    ``{name: type}`` (nested subsystem blocks as ``"sub.g"``). ``prefix`` is the dotted name
    of the enclosing subsystem (``"ctl."``), for messages and for the table headers."""
    table = prefix.replace(".", ".blocks.")  # "ctl." -> "ctl.blocks." ([blocks.ctl.blocks.g])
    if not isinstance(blocks, Mapping) or not blocks:
        where = f"subsystem {prefix[:-1]!r}" if prefix else "the file"
        raise loc.error(f"{where} has no blocks: add tables [blocks.{table}NAME] with a type")
    types: dict[str, str] = {}
    for local, spec in blocks.items():
        name = prefix + local
        line = loc.block_line(table + local)
        if not isinstance(spec, Mapping):
            raise loc.error(f"blocks.{table}{local} must be a table [blocks.{table}{local}]", line)
        params = dict(spec)
        type_name = params.pop("type", None)
        watch = params.pop("watch", True)
        if not isinstance(watch, bool):
            raise loc.error(
                f"block {name!r}: watch must be true or false (false: do not stop a diverging "
                f"learner), got {watch!r}",
                loc.block_line(table + local, "watch"),
            )
        if not isinstance(type_name, str):
            raise loc.error(
                f'block {name!r} needs type = "..."; accepted types: '
                + ", ".join(registry.names()),
                line,
            )
        if type_name == "SSP":
            block = _ssp(name, params, loc, base_dir, table + local)
            _add(diagram, local, block, loc, line)
            types[name] = type_name
            continue
        if type_name == "Subsystem":
            block, inner_types = _subsystem(name, params, loc, registry, base_dir, table + local)
            _add(diagram, local, block, loc, line)
            types[name] = type_name
            types.update(inner_types)
            continue
        try:
            factory, path_params = registry.get(type_name)
        except KeyError as exc:
            raise loc.error(
                f"block {name!r}: {exc.args[0]}", loc.block_line(table + local, "type")
            ) from None
        except (ImportError, AttributeError) as exc:
            raise loc.error(
                f"block {name!r}: block type {type_name!r} is registered but cannot be imported: "
                f"{type(exc).__name__}: {exc}",
                loc.block_line(table + local, "type"),
            ) from exc
        try:
            signed = registry.signature_for(type_name, params)
        except ValueError as exc:
            raise loc.error(
                f"block {name!r} ({type_name}): {exc}", loc.block_line(table + local, "name")
            ) from None
        signed = signed or factory
        accepted, required, var_kw = _accepted_parameters(signed)
        if not var_kw:
            message = _unknown_keys(params, accepted, f"block {name!r} ({type_name})")
            if message:
                key = next(k for k in params if k not in accepted)
                raise loc.error(message, loc.block_line(table + local, key))
        for key, value in params.items():
            problem = type_problem(signed, key, value)
            if problem:
                raise loc.error(
                    f"block {name!r} ({type_name}): {problem}", loc.block_line(table + local, key)
                )
        missing = [r for r in required if r not in params]
        if missing:
            raise loc.error(
                f"block {name!r} ({type_name}) needs {', '.join(missing)}; "
                + accepted_text(accepted),
                line,
            )
        for p in path_params:
            if isinstance(params.get(p), str):
                params[p] = str(path_from_file(base_dir, params[p]))
        try:
            block = factory(**params)
        except Exception as exc:  # noqa: BLE001 - any construction failure becomes a file error
            raise loc.error(
                f"block {name!r} ({type_name}): {type(exc).__name__}: {exc}", line
            ) from exc
        _add(diagram, local, block, loc, line, watch)
        types[name] = type_name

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
    return types


def _add(
    diagram: Diagram, name: str, block: Any, loc: _Locator, line: int | None, watch: bool = True
) -> None:
    try:
        diagram.add(name, block, watch=watch)
    except (TypeError, ValueError) as exc:
        raise loc.error(str(exc), line) from None


def _ssp(name: str, params: dict, loc: _Locator, base_dir: str | Path, table: str) -> Subsystem:
    """A ``type = "SSP"`` block: the system of an SSP 1.0 archive as a subsystem."""
    from nnpid_cosim.diagram.ssp import SSPError, from_ssp

    message = _unknown_keys(params, ("file", "inputs", "outputs"), f"block {name!r} (SSP)")
    if message:
        key = next(k for k in params if k not in ("file", "inputs", "outputs"))
        raise loc.error(message, loc.block_line(table, key))
    if not isinstance(params.get("file"), str):
        raise loc.error(f'block {name!r} (SSP) needs file = "system.ssp"', loc.block_line(table))
    path = path_from_file(base_dir, params["file"])
    try:
        inner = from_ssp(path)
        return Subsystem(inner, params.get("inputs", {}), params.get("outputs", {}))
    except (SSPError, ValueError, OSError) as exc:
        raise loc.error(f"block {name!r} (SSP): {exc}", loc.block_line(table, "file")) from None


#: keys of a ``type = "Subsystem"`` table
SUBSYSTEM_KEYS = ("type", "inputs", "outputs", "blocks", "connections", "file", "description")


def _subsystem(
    name: str,
    params: dict[str, Any],
    loc: _Locator,
    registry: BlockRegistry,
    base_dir: str | Path,
    table: str,
) -> tuple[Subsystem, dict[str, str]]:
    """A ``type = "Subsystem"`` block: inline ``blocks`` and ``connections``, or ``file``."""
    line = loc.block_line(table)
    message = _unknown_keys(params, SUBSYSTEM_KEYS[1:], f"block {name!r} (Subsystem)")
    if message:
        key = next(k for k in params if k not in SUBSYSTEM_KEYS)
        raise loc.error(message, loc.block_line(table, key))
    for key in ("inputs", "outputs"):
        value = params.get(key, {})
        if not isinstance(value, Mapping):
            raise loc.error(
                f'block {name!r} (Subsystem): {key} must be a table {{ port = "block.port" }}',
                loc.block_line(table, key),
            )
    if "file" in params:
        if "blocks" in params or "connections" in params:
            raise loc.error(
                f'block {name!r} (Subsystem): give either file = "inner.toml" or inline blocks, '
                "not both",
                line,
            )
        if not isinstance(params["file"], str):
            raise loc.error(f"block {name!r} (Subsystem): file must be a string", line)
        path = path_from_file(base_dir, params["file"])
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise loc.error(
                f"block {name!r} (Subsystem): {path}: cannot read the diagram file: {exc.strerror}",
                loc.block_line(table, "file"),
            ) from None
        inner_loc = _Locator(text, str(path))
        doc = _parse(text, inner_loc)
        inner = Diagram()
        try:
            with including(loc.source, path):
                inner_types = _build_into(
                    inner, doc.get("blocks", {}), doc.get("connections", []), inner_loc,
                    registry, path.parent,
                )  # fmt: skip
        except IncludeError as exc:
            raise loc.error(
                f"block {name!r} (Subsystem): {exc}", loc.block_line(table, "file")
            ) from None
        inner_types = {f"{name}.{k}": v for k, v in inner_types.items()}
    else:
        try:
            check_inline_depth(f"{name}.")
        except IncludeError as exc:
            raise loc.error(f"block {name!r} (Subsystem): {exc}", line) from None
        inner = Diagram()
        inner_types = _build_into(
            inner, params.get("blocks", {}), params.get("connections", []), loc, registry,
            base_dir, prefix=f"{name}.",
        )  # fmt: skip
    try:
        block = Subsystem(inner, params.get("inputs", {}), params.get("outputs", {}))
    except ValueError as exc:
        text = str(exc).removeprefix("Subsystem: ")
        raise loc.error(f"block {name!r}: subsystem {text}", line) from None
    return block, inner_types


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
    doc = _parse(text, loc)
    run = doc.get("run", {})
    if not isinstance(run, Mapping):
        raise loc.error("'run' must be a table [run]", loc.line_of(r"^\s*run\s*="))
    message = _unknown_keys(run, RUN_KEYS, "[run]")
    if message:
        key = next(k for k in run if k not in RUN_KEYS)
        raise loc.error(message, loc.line_of(rf"^\s*{re.escape(key)}\s*="))
    if "t_end" not in run:
        raise loc.error("[run] needs t_end (the end time in s)", loc.line_of(r"^\s*\[\s*run"))
    step = _number(run.get("step", STEP), "step", loc, loc.line_of(r"^\s*step\s*="))
    t0 = _number(run.get("t0", 0.0), "t0", loc, loc.line_of(r"^\s*t0\s*="))
    t_end = _number(run["t_end"], "t_end", loc, loc.line_of(r"^\s*t_end\s*="))
    record = run.get("record")
    if record is not None and (
        not isinstance(record, list) or not all(isinstance(r, str) for r in record)
    ):
        raise loc.error(
            "[run] record must be a list of 'block.port' strings", loc.line_of(r"^\s*record")
        )
    mode = run.get("mode", "auto")
    try:
        check_run_mode(mode)
    except ValueError as exc:
        raise loc.error(f"[run] {exc}", loc.line(("run",), ("mode",))) from None
    try:
        diagram = Diagram(step=step, t0=t0)
    except ValueError as exc:
        raise loc.error(f"[run] {exc}", loc.line_of(r"^\s*\[\s*run")) from None

    types = _build_into(
        diagram, doc.get("blocks", {}), doc.get("connections", []), loc, registry, base_dir
    )

    description = doc.get("description", "")
    fmu = FmuPorts()
    if "fmu" in doc:
        fmu = parse_fmu_table(
            doc["fmu"],
            lambda message, key: loc.error(
                message,
                loc.line(("fmu",), (key,)) if key else loc.line_of(r"^\s*\[\s*fmu\s*\]"),
            ),
        )
    return DiagramFile(
        diagram=diagram,
        t_end=t_end,
        record=record,
        description=str(description),
        source=source,
        block_types=types,
        mode=mode,
        fmu=fmu,
    )


def load_diagram(path: str | Path, *, registry: BlockRegistry | None = None) -> DiagramFile:
    """Load a diagram file (TOML). See the module docstring for the format."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DiagramFileError(f"{path}: cannot read the diagram file: {exc.strerror}") from None
    return loads_diagram(text, base_dir=path.parent, source=str(path), registry=registry)
