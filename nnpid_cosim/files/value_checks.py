"""Value checks of diagram files: numbers written as text or as booleans, and file paths
relative to the diagram file (used by :mod:`nnpid_cosim.files.diagram_file`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["is_float_text", "non_number_leaf", "path_from_file"]


def is_float_text(text: str) -> bool:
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
