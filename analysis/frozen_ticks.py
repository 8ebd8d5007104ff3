"""Fix a laid-out figure's ticks so that writing it (PNG, then PDF) does not recompute them.

Matplotlib locates and formats the ticks of every axis anew at every draw: once for the
layout (``tight_layout``, where a figure uses it), once per file written. :func:`freeze_ticks`,
called when the
figure's limits and layout are final, replaces each axis's major locator by the locations
it gives now (:class:`~matplotlib.ticker.FixedLocator`) and its formatter by the labels it
gives now (:class:`~matplotlib.ticker.FixedFormatter`), so the later draws show the very
same ticks and labels at a fraction of the cost. An axis whose formatter shows an offset or
a scale (``1e-5``, ``+1e3`` beside the axis) keeps its formatter, which draws that text.
The tick space a locator uses is in points, so the ticks do not depend on the dpi a file
is written at.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.ticker import FixedFormatter, FixedLocator

__all__ = ["freeze_ticks"]


def freeze_ticks(fig: Figure) -> None:
    """Replace the major locator and formatter of every axis of ``fig`` by fixed ones
    giving the same ticks and labels (see the module docstring). Call it last."""
    for ax in fig.get_axes():
        for axis in (ax.xaxis, ax.yaxis):
            locations = [float(x) for x in axis.get_majorticklocs()]
            formatter = axis.get_major_formatter()
            labels = formatter.format_ticks(locations)
            axis.set_major_locator(FixedLocator(locations))
            if formatter.get_offset() == "":
                axis.set_major_formatter(FixedFormatter(labels))
