"""The figures of a run: angles, errors and drive commands per scenario, the learned gains.

Each scenario figure has four panels, one per joint, with every controller overlaid, against
time in seconds:

- ``<scenario>_angles``: the joint angles q_j(t) and the reference r_j(t) (black, dashed), deg;
- ``<scenario>_errors``: the tracking errors e_j(t) = r_j(t) - q_j(t) and the zero line, deg,
  with an inset showing the last 60 % of the run on its own scale;
- ``<scenario>_u``: the drive commands u_j(t) (V) and the +-5 V limit.

``gains``: the effective gains Kp (V/rad), Ki (V/(rad s)) and Kd (V s/rad) of the learning
controllers over time, one row per gain and one column per joint (:func:`gains_figure`).

``repeated-steps_learning``: the learning curves of the repeated-steps task, the IAE of each
of its five moves (deg s, median over the seeds with the interquartile range as a band) per
controller, one panel per joint (:func:`learning_curve_figure`).

Every figure is written as PNG and as vector PDF. When an event instant (the disturbance,
the payload change) is given it is marked by a vertical line in every panel. The input of
the scenario figures is a mapping ``controller -> trace`` where a trace is a mapping with
``"t"`` (N,) in s, ``"r"`` and ``"q"`` (N, 4) in rad and, for ``u``, ``"u"`` (N, 4) in V.
Matplotlib runs with the non-interactive Agg backend; nothing is shown on screen.

The lines of the time plots are drawn with the samples of their min/max envelope
(:mod:`~nnpid_cosim.analysis.decimate`): about two points per pixel of their axes at the
PNG's resolution, a subset of the samples that keeps every peak, overshoot and step edge.
Once a figure is laid out its ticks are fixed (:mod:`~nnpid_cosim.analysis.frozen_ticks`),
so writing the PNG and the PDF does not locate and format them again. Writing the files
(formats, resolution, no date) is :mod:`~nnpid_cosim.analysis.figure_files`; its names are
also importable from here.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .decimate import pixel_buckets, plot_envelope  # noqa: E402
from .figure_files import FIGURE_FORMATS, PNG_DPI, fixed_metadata, save_figure  # noqa: E402
from .frozen_ticks import freeze_ticks  # noqa: E402
from .panel_layout import panel_layout  # noqa: E402
from .tables import CONTROLLER_LABELS  # noqa: E402

__all__ = [
    "angles_figure",
    "errors_figure",
    "u_figure",
    "gains_figure",
    "learning_curve_figure",
    "save_figure",
    "save_scenario_figures",
    "CONTROLLER_STYLES",
    "FIGURE_FORMATS",
    "PNG_DPI",
    "fixed_metadata",
]

#: Line colour and width per registered controller (the same in every figure).
CONTROLLER_STYLES: dict[str, dict[str, object]] = {
    "nnpid-ac": {"color": "tab:red", "linewidth": 1.8},
    "ckf-nnpid": {"color": "tab:blue", "linewidth": 1.3},
    "nnpid": {"color": "tab:green", "linewidth": 1.3},
    "pid": {"color": "tab:orange", "linewidth": 1.3},
    "pid-tuned": {"color": "tab:purple", "linewidth": 1.3},
    "nnpid-ac-stroud": {"color": "tab:brown", "linewidth": 1.3, "linestyle": "-."},
    "pid-search": {"color": "tab:gray", "linewidth": 1.3, "linestyle": "--"},
}
_EXTRA_COLORS = ("tab:pink", "tab:olive", "tab:cyan", "tab:gray")

Trace = Mapping[str, np.ndarray]


def _check_traces(traces: Mapping[str, Trace]) -> dict[str, tuple[np.ndarray, ...]]:
    if not traces:
        raise ValueError("no traces given")
    out = {}
    for name, trace in traces.items():
        for key in ("t", "r", "q"):
            if key not in trace:
                raise ValueError(f"trace of {name!r} lacks {key!r}")
        t = np.asarray(trace["t"], dtype=float)
        r = np.asarray(trace["r"], dtype=float)
        q = np.asarray(trace["q"], dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"trace of {name!r}: t must be 1-D with >= 2 samples, got {t.shape}")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise ValueError(f"trace of {name!r}: q must have shape ({t.size}, J), got {q.shape}")
        if r.shape != q.shape:
            raise ValueError(f"trace of {name!r}: r must have shape {q.shape}, got {r.shape}")
        out[name] = (t, np.degrees(r), np.degrees(q))
    widths = {v[2].shape[1] for v in out.values()}
    if len(widths) != 1:
        raise ValueError(f"traces have different numbers of joints: {sorted(widths)}")
    return out


def _style(name: str, index: int) -> dict[str, object]:
    if name in CONTROLLER_STYLES:
        return dict(CONTROLLER_STYLES[name])
    return {"color": _EXTRA_COLORS[index % len(_EXTRA_COLORS)], "linewidth": 1.3}


def _order(names: list[str]) -> list[str]:
    known = [c for c in CONTROLLER_STYLES if c in names]
    return known + [c for c in names if c not in CONTROLLER_STYLES]


def _zoom_inset(
    ax: plt.Axes,
    data: Mapping[str, tuple[np.ndarray, ...]],
    names: list[str],
    joint: int,
    disturbance_time: float | None,
    buckets: int,
) -> None:
    """An inset with the errors of the last 60 % of the run on their own scale (deg).

    The steady-state errors (hundredths of a degree) are invisible on the scale of the
    initial error (tens of degrees); the inset shows them.
    """
    t_end = max(float(v[0][-1]) for v in data.values())
    t_start = min(float(v[0][0]) for v in data.values())
    t_zoom = t_start + 0.4 * (t_end - t_start)
    peak = 0.0
    for name in names:
        t, r_deg, q_deg = data[name]
        sel = t >= t_zoom
        if np.any(sel):
            peak = max(peak, float(np.max(np.abs(r_deg[sel, joint] - q_deg[sel, joint]))))
    # the inset goes where the large initial error is not: above the zero line for a step up
    first = [data[name][1][0, joint] - data[name][2][0, joint] for name in names]
    bottom = 0.42 if float(np.mean(first)) >= 0.0 else 0.08
    inset = ax.inset_axes((0.45, bottom, 0.52, 0.5))
    inset.axhline(0.0, color="black", linewidth=0.6)
    for i, name in enumerate(names):
        t, r_deg, q_deg = data[name]
        sel = t >= t_zoom
        style = _style(name, i)
        style["linewidth"] = 1.0
        plot_envelope(inset, t[sel], r_deg[sel, joint] - q_deg[sel, joint], buckets, **style)
    if disturbance_time is not None and disturbance_time >= t_zoom:
        inset.axvline(disturbance_time, color="0.35", linestyle=":", linewidth=1.0)
    limit = 1.15 * max(peak, 1e-3)
    inset.set_xlim(t_zoom, t_end)
    inset.set_ylim(-limit, limit)
    inset.tick_params(labelsize=7)
    inset.set_title(f"zoom: t >= {t_zoom:.3g} s (deg)", fontsize=7, pad=2, y=1.0)
    inset.grid(True, alpha=0.3)


def _figure(
    traces: Mapping[str, Trace],
    kind: str,
    scenario: str,
    disturbance_time: float | None,
    title: str | None,
) -> Figure:
    data = _check_traces(traces)
    n_joints = next(iter(data.values()))[2].shape[1]
    n_cols = 2 if n_joints > 1 else 1
    n_rows = int(np.ceil(n_joints / n_cols))
    fig, axes = plt.subplots(
        n_rows, n_cols, figsize=(11.0, 3.1 * n_rows + 1.2), sharex=True, squeeze=False
    )
    names = _order(list(data))
    buckets = pixel_buckets(fig.get_figwidth() / n_cols, PNG_DPI)  # an upper bound
    for j in range(n_joints):
        ax = axes.flat[j]
        if kind == "angles":
            t_ref, r_deg, _ = data[names[0]]
            plot_envelope(ax, t_ref, r_deg[:, j], buckets, color="black", linestyle="--",
                          linewidth=1.2, label="reference", zorder=5)  # fmt: skip
        else:
            ax.axhline(0.0, color="black", linewidth=0.8, zorder=1)
        for i, name in enumerate(names):
            t, r_deg, q_deg = data[name]
            y = q_deg[:, j] if kind == "angles" else r_deg[:, j] - q_deg[:, j]
            plot_envelope(ax, t, y, buckets, label=CONTROLLER_LABELS.get(name, name), zorder=3,
                          **_style(name, i))  # fmt: skip
        if disturbance_time is not None:
            ax.axvline(disturbance_time, color="0.35", linestyle=":", linewidth=1.4,
                       label=f"disturbance (t = {disturbance_time:g} s)", zorder=2)  # fmt: skip
        if kind == "errors":
            _zoom_inset(ax, data, names, j, disturbance_time, max(1, int(0.52 * buckets) + 1))
        # a given y: matplotlib skips placing the title by the x axis's tight bbox at every
        # draw (8 % of a figure's time; the same pixels: the axes have no top ticks)
        ax.set_title(f"joint {j + 1}", y=1.0)
        quantity = "angle" if kind == "angles" else "error r - q"
        ax.set_ylabel(f"{quantity} (deg)")
        ax.grid(True, alpha=0.3)
        if j >= n_joints - n_cols:
            ax.set_xlabel("time (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    for k in range(n_joints, n_rows * n_cols):
        axes.flat[k].set_visible(False)
    t_all = np.concatenate([v[0] for v in data.values()])
    axes.flat[0].set_xlim(float(t_all.min()), float(t_all.max()))
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), frameon=False)
    if title is None:
        what = "Joint angles" if kind == "angles" else "Tracking errors"
        title = f"{what}, scenario '{scenario}'"
    fig.suptitle(title, fontsize=13)
    panel_layout(fig, axes, n_legend_rows=int(np.ceil(len(labels) / 4)), hspace=0.17)
    freeze_ticks(fig)
    return fig


def angles_figure(
    traces: Mapping[str, Trace],
    *,
    scenario: str,
    disturbance_time: float | None = None,
    title: str | None = None,
) -> Figure:
    """Joint angles of every controller against the reference, one panel per joint.

    Parameters
    ----------
    traces : mapping of str to trace
        ``controller -> {"t": (N,) s, "r": (N, J) rad, "q": (N, J) rad}``; controllers may
        have different time grids. The reference drawn is the first listed controller's.
    scenario : str
        Scenario name, used in the title.
    disturbance_time : float, optional
        Time (s) of the disturbance, marked by a vertical dotted line.
    title : str, optional
        Figure title; default ``"Joint angles, scenario '<scenario>'"``.

    Returns
    -------
    matplotlib.figure.Figure
        Angles in degrees against time in seconds. The caller closes it.
    """
    return _figure(traces, "angles", scenario, disturbance_time, title)


def errors_figure(
    traces: Mapping[str, Trace],
    *,
    scenario: str,
    disturbance_time: float | None = None,
    title: str | None = None,
) -> Figure:
    """Tracking errors ``r - q`` (deg) of every controller, one panel per joint.

    Parameters are those of :func:`angles_figure`.
    """
    return _figure(traces, "errors", scenario, disturbance_time, title)


def u_figure(
    traces: Mapping[str, Trace],
    *,
    scenario: str,
    disturbance_time: float | None = None,
    u_max: float = 5.0,
    title: str | None = None,
) -> Figure:
    """Drive commands u (V) of every controller, one panel per joint, with the +-u_max limit.

    Parameters
    ----------
    traces : mapping of str to trace
        controller -> trace with ``"t"`` (N,) in s and ``"u"`` (N, J) in V.
    scenario : str
        Scenario name (title).
    disturbance_time : float, optional
        Time (s) of the event to mark.
    u_max : float
        The drive's limit (V), drawn as two dashed lines.
    title : str, optional
        Figure title.
    """
    series = {}
    for name, trace in traces.items():
        if "t" not in trace or "u" not in trace:
            raise ValueError(f"trace of {name!r} needs 't' and 'u'")
        series[name] = (np.asarray(trace["t"], float), np.asarray(trace["u"], float))
    fig = _panel_figure(
        {"u": series}, {"u": "u (V)"}, title or f"Drive commands, scenario '{scenario}'",
        disturbance_time, limits={"u": u_max},
    )  # fmt: skip
    return fig


#: The gains of :func:`gains_figure`: logged signal -> axis label.
_GAIN_LABELS = {"kp": "Kp (V/rad)", "ki": "Ki (V/(rad s))", "kd": "Kd (V s/rad)"}


def gains_figure(
    gains: Mapping[str, Mapping[str, np.ndarray]],
    *,
    scenario: str,
    disturbance_time: float | None = None,
    title: str | None = None,
) -> Figure:
    """The learned gains over time: rows Kp, Ki, Kd; one column per joint; learners overlaid.

    Parameters
    ----------
    gains : mapping
        controller -> ``{"t": (N,) s, "kp": (N, J) V/rad, "ki": (N, J) V/(rad s),
        "kd": (N, J) V s/rad}`` (the controllers' logged ``kp``, ``ki``, ``kd``).
    scenario : str
        Scenario name (title).
    disturbance_time : float, optional
        Time (s) of the event to mark.
    title : str, optional
        Figure title.
    """
    if not gains:
        raise ValueError("no gains given")
    rows: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {k: {} for k in _GAIN_LABELS}
    for name, g in gains.items():
        missing = [k for k in ("t", *_GAIN_LABELS) if k not in g]
        if missing:
            raise ValueError(f"gains of {name!r} lack {missing}")
        for k in _GAIN_LABELS:
            rows[k][name] = (np.asarray(g["t"], float), np.asarray(g[k], float))
    return _panel_figure(rows, _GAIN_LABELS, title or f"Learned gains, scenario '{scenario}'",
                         disturbance_time, by_row=True)  # fmt: skip


def learning_curve_figure(
    rows: list[Mapping[str, object]], *, scenario: str = "repeated-steps", n_joints: int = 4
) -> Figure:
    """IAE per move (deg s) against the move number, per controller; a panel per joint.

    Parameters
    ----------
    rows : list of mappings
        Rows of ``metrics.csv`` with ``scenario``, ``controller``, ``joint`` and the columns
        ``iae_move1_deg_s`` .. ``iae_move5_deg_s``; those of ``scenario`` are drawn (the median
        over the seeds, with the interquartile range as a band where there are several;
        missing values are left out).
    scenario : str
        The task whose rows are drawn.
    n_joints : int
        Number of panels.
    """
    columns = [f"iae_move{i}_deg_s" for i in range(1, 6)]
    mine = [r for r in rows if r.get("scenario") == scenario]
    if not mine:
        raise ValueError(f"no rows of scenario {scenario!r} to draw learning curves from")
    controllers = _order(sorted({str(r["controller"]) for r in mine}))
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 6.5), sharex=True, squeeze=False)
    moves = np.arange(1, len(columns) + 1)
    for j in range(n_joints):
        ax = axes.flat[j]
        for k, name in enumerate(controllers):
            sel = [r for r in mine if r["controller"] == name and int(r["joint"]) == j + 1]  # type: ignore[call-overload]
            values = np.array([[float(r[c]) for c in columns] for r in sel])  # type: ignore[arg-type]
            if values.size == 0 or np.all(np.isnan(values)):
                continue
            style = _style(name, k)
            with warnings.catch_warnings():  # a move the run does not reach: NaN, not drawn
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(values, axis=0)
            ax.plot(moves, med, marker="o", label=CONTROLLER_LABELS.get(name, name), **style)
            if values.shape[0] > 1:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    lo, hi = np.nanpercentile(values, [25, 75], axis=0)
                ax.fill_between(moves, lo, hi, color=style["color"], alpha=0.15)
        ax.set_title(f"joint {j + 1}", y=1.0)
        ax.set_xticks(moves)
        ax.set_ylabel("IAE of the move (deg s)")
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("move (odd: to q_ref, even: back to q0)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.95),
                   ncol=min(len(labels), 5), fontsize=8)  # fmt: skip
    fig.suptitle(f"Learning curves, task '{scenario}'", y=0.99)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    freeze_ticks(fig)
    return fig


def _panel_figure(
    rows: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]],
    ylabels: Mapping[str, str],
    title: str,
    disturbance_time: float | None,
    *,
    limits: Mapping[str, float] | None = None,
    by_row: bool = False,
) -> Figure:
    """Panels of signals per joint: ``by_row`` one row per quantity and a column per joint,
    else a 2 x 2 grid of joints for the one quantity."""
    first = next(iter(next(iter(rows.values())).values()))
    n_joints = first[1].shape[1] if first[1].ndim == 2 else 1
    if by_row:
        n_rows, n_cols = len(rows), n_joints
        size = (3.0 * n_cols + 1.0, 2.4 * n_rows + 1.2)
    else:
        n_cols = 2 if n_joints > 1 else 1
        n_rows = int(np.ceil(n_joints / n_cols))
        size = (11.0, 3.1 * n_rows + 1.2)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=size, sharex=True, squeeze=False)
    buckets = pixel_buckets(size[0] / n_cols, PNG_DPI)  # an upper bound
    for r, (key, series) in enumerate(rows.items()):
        names = _order(list(series))
        for j in range(n_joints):
            ax = axes[r, j] if by_row else axes.flat[j]
            for i, name in enumerate(names):
                t, y = series[name]
                y = y.reshape(len(t), -1)
                plot_envelope(ax, t, y[:, j], buckets, label=CONTROLLER_LABELS.get(name, name),
                              **_style(name, i))  # fmt: skip
            if limits and key in limits:
                for sign in (1.0, -1.0):
                    ax.axhline(sign * limits[key], color="black", linestyle="--",
                               linewidth=0.8)  # fmt: skip
            if disturbance_time is not None:
                ax.axvline(disturbance_time, color="0.35", linestyle=":", linewidth=1.2)
            ax.set_title(f"joint {j + 1}", fontsize=9, y=1.0)
            if j == 0 or not by_row:
                ax.set_ylabel(ylabels[key])
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    if not by_row:
        for k in range(n_joints, n_rows * n_cols):
            axes.flat[k].set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), frameon=False)
    fig.suptitle(title, fontsize=13)
    panel_layout(fig, axes, n_legend_rows=int(np.ceil(len(labels) / 4)), hspace=0.16)
    freeze_ticks(fig)
    return fig


def save_scenario_figures(
    traces: Mapping[str, Trace],
    out_dir: str | os.PathLike[str],
    *,
    scenario: str,
    disturbance_time: float | None = None,
    dpi: int = PNG_DPI,
) -> list[Path]:
    """Write ``<scenario>_angles``, ``<scenario>_errors`` and, when the traces have ``u``,
    ``<scenario>_u`` into ``out_dir``, each as PNG and PDF.

    Parameters
    ----------
    traces : mapping of str to trace
        As for :func:`angles_figure` (angles in rad).
    out_dir : path
        Output folder (created if missing).
    scenario : str
        Scenario name: the file-name prefix and part of the titles.
    disturbance_time : float, optional
        Time (s) of the disturbance to mark.
    dpi : int
        Resolution of the PNG files.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    makers = [("angles", angles_figure), ("errors", errors_figure)]
    if all("u" in tr for tr in traces.values()):
        makers.append(("u", u_figure))
    for kind, make in makers:
        fig = make(traces, scenario=scenario, disturbance_time=disturbance_time)
        paths += save_figure(fig, out / f"{scenario}_{kind}", dpi=dpi)
    return paths
