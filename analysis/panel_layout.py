"""The panels of a figure placed without measuring every text: fixed margins, and the room the
y tick labels need.

``tight_layout`` finds the margins of a figure by measuring the extent of every text in it
(tick labels, titles, labels, the insets' too): a quarter of the time it takes to draw one
of the report's panel figures. In those figures the only text whose size varies from one
figure to the next is the y tick labels (``-80`` or ``-0.0125``); the titles, the x tick
labels and the legend take the same room in every one. :func:`panel_layout` therefore fixes
the margins above and below, and measures only the y tick labels to make room left of each
column.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PANEL_MARGINS_IN", "Y_ROOM_IN", "panel_layout"]

#: margins of the panel figures (inches): right of the panels; above them, the title and the
#: panel titles; between the panels and the legend, the x tick labels and the x label
PANEL_MARGINS_IN = {"right": 0.18, "top": 0.70, "above_legend": 0.60}

#: room (inches) left of a column's y tick labels: the tick marks and pads, and the y label
#: with its pad where the column has one; and the space kept between two columns
Y_ROOM_IN = {"with_label": 0.36, "without_label": 0.16, "between_columns": 0.10}


def _tick_label_width(ax: Any, renderer: Any) -> float:
    """The width (inches) of the widest y tick label ``ax`` will draw."""
    low, high = sorted(ax.get_ylim())
    locations = [x for x in ax.yaxis.get_majorticklocs() if low <= x <= high]
    if not locations:
        return 0.0
    font = ax.yaxis.get_major_ticks()[0].label1.get_fontproperties()
    labels = ax.yaxis.get_major_formatter().format_ticks(locations)
    widths = [renderer.get_text_width_height_descent(s, font, ismath=False)[0] for s in labels]
    return max(widths) / ax.figure.dpi


def panel_layout(fig: Any, axes: np.ndarray, *, n_legend_rows: int, hspace: float) -> None:
    """Place the panels of ``fig``, a figure with a legend of ``n_legend_rows`` rows at the
    bottom (module docstring).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, its texts and limits final.
    axes : numpy.ndarray of Axes, shape (rows, columns)
        Its panels (hidden ones allowed).
    n_legend_rows : int
        Rows of the figure legend under the panels (its top at ``0.035 n + 0.02`` of the
        figure's height).
    hspace : float
        Space between panel rows, a fraction of a panel's height.

    The margins above and below are :data:`PANEL_MARGINS_IN`; left of each column, the
    widest y tick label of its panels plus :data:`Y_ROOM_IN`.
    """
    width, height = fig.get_size_inches()
    legend = 0.035 * n_legend_rows + 0.02  # figure fraction under the legend's top
    fig.subplots_adjust(  # first the heights: the y ticks depend on them
        top=1.0 - PANEL_MARGINS_IN["top"] / height,
        bottom=legend + PANEL_MARGINS_IN["above_legend"] / height,
        hspace=hspace,
    )
    renderer = fig.canvas.get_renderer()

    def room(column: int) -> float:
        shown = [ax for ax in axes[:, column] if ax.get_visible()]
        if not shown:
            return 0.0
        labelled = any(ax.get_ylabel() for ax in shown)
        widest = max(_tick_label_width(ax, renderer) for ax in shown)
        return widest + Y_ROOM_IN["with_label" if labelled else "without_label"]

    n_cols = axes.shape[1]
    left = room(0)
    gap = max((room(c) for c in range(1, n_cols)), default=0.0) + Y_ROOM_IN["between_columns"]
    panel_width = (width - left - PANEL_MARGINS_IN["right"] - gap * (n_cols - 1)) / n_cols
    fig.subplots_adjust(
        left=left / width,
        right=1.0 - PANEL_MARGINS_IN["right"] / width,
        wspace=gap / panel_width,
    )
