"""Value checks of diagram files: numbers written as text or as booleans, and file paths
relative to the diagram file, and whether a value fits a parameter's annotation
(:func:`type_problem`; used by :mod:`nnpid_cosim.files.diagram_file`)."""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["is_float_text", "non_number_leaf", "path_from_file", "type_problem"]


def is_float_text(text: str) -> bool:
    """Whether ``text`` reads as a float (``float(text)`` succeeds: ``"1e-3"``, ``"nan"``)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def non_number_leaf(value: Any) -> Any:
    """The first element of a nested list that is not a number (a string, a bool), or None."""
    for item in value:
        if isinstance(item, list):
            bad = non_number_leaf(item)
            if bad is not None:
                return bad
        elif isinstance(item, bool) or not isinstance(item, (int, float)):
            return item
    return None


def path_from_file(base_dir: str | Path, value: str) -> Path:
    """A path written in a diagram file: absolute, or relative to the file's folder
    ``base_dir`` (made absolute, so it does not depend on the working directory later)."""
    path = Path(value).expanduser()
    return path if path.is_absolute() else Path(base_dir).expanduser().absolute() / path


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
    "ArrayLike": {"number", "list"},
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


def type_problem(factory: Callable[..., Any], key: str, value: Any) -> str | None:
    """Why ``value`` does not fit the annotation of parameter ``key``, or None."""
    try:
        parameter = inspect.signature(factory).parameters.get(key)
    except (TypeError, ValueError):
        return None
    kinds = None if parameter is None else _annotation_kinds(parameter.annotation)
    if kinds is None:
        return None
    if _kind_of(value) in kinds:
        if "number" not in kinds or not isinstance(value, list):
            return None
        bad = non_number_leaf(value)
        if bad is None:
            return None
        return (
            f"parameter {key!r} must be a number or a list of numbers, got {value!r} (the "
            f"element {bad!r} is {_KIND_TEXT.get(_kind_of(bad), type(bad).__name__)}: write "
            "numbers without quotes; true and false are not numbers)"
        )
    wanted = " or ".join(_KIND_TEXT[k] for k in sorted(kinds) if k != "integer" or len(kinds) == 1)
    message = f"parameter {key!r} must be {wanted or 'left out'}, got {value!r}"
    if isinstance(value, str) and "number" in kinds and is_float_text(value):
        return message + f" (a number in quotes: write {key} = {value.strip()} without them)"
    if isinstance(value, bool) and "number" in kinds:
        return message + " (true and false are not numbers: write 1.0 or 0.0)"
    m = _NUMBER_WITH_UNIT.match(value) if isinstance(value, str) else None
    if m and "number" in kinds:
        factor = _UNIT_FACTORS.get(m.group(2))
        si = f": write {key} = {float(m.group(1)) * factor:.12g}" if factor else ""
        message += f" (diagram files take plain numbers in SI units, without the unit{si})"
    return message
