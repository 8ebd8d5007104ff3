"""Figures as files: the formats, the PNG resolution, and the atomic, date-free write.

Every figure of a run is written as PNG (for reading) and PDF (for printing), each atomically
(a file is complete or absent), and without a creation date in its metadata, so that the same
figure gives the same bytes on every run. This module imports matplotlib only when
:func:`save_figure` closes a figure.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .atomic import atomic_path

__all__ = ["FIGURE_FORMATS", "PNG_DPI", "fixed_metadata", "save_figure"]

#: The formats every figure is written in: a raster for reading, a vector for printing.
FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf")

#: The resolution of the PNG files (dots per inch); the lines keep two points per pixel.
PNG_DPI = 130


def fixed_metadata(fmt: str) -> dict[str, Any] | None:
    """The ``savefig(metadata=...)`` that leaves the date out of a PDF or an SVG, so that the
    same figure gives the same bytes on every run (a PNG has no date); None for the others."""
    return {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt.lower())


def save_figure(fig: Any, stem: str | os.PathLike[str], *, dpi: int = PNG_DPI) -> list[Path]:
    """Write the matplotlib figure ``fig`` as ``stem.png`` and ``stem.pdf``
    (:data:`FIGURE_FORMATS`), each atomically (a file is complete or absent) and without a
    date, and close it. ``dpi``: the PNG's resolution (dots per inch)."""
    import matplotlib.pyplot as plt

    paths = []
    try:
        for fmt in FIGURE_FORMATS:
            path = Path(f"{stem}.{fmt}")
            with atomic_path(path) as tmp:
                fig.savefig(
                    tmp, format=fmt, dpi=dpi if fmt == "png" else None, metadata=fixed_metadata(fmt)
                )
            paths.append(path)
    finally:
        plt.close(fig)
    return paths
