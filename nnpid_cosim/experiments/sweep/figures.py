"""The figures of a sweep (:func:`sweep_figures`): each metric's distribution per
controller, and each metric against each swept variable.

Each figure is drawn on its own (:func:`figure_jobs` lists them, :func:`draw_figure` draws
one from the rows), so that the workers of a sweep can draw them side by side
(:func:`sweep_figures` with a running ``pool``); a figure is the same file, byte for byte,
whichever process drew it.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.analysis.atomic import atomic_path
from nnpid_cosim.analysis.tables import CONTROLLER_LABELS
from nnpid_cosim.experiments.sweep.stats import percentile
from nnpid_cosim.experiments.sweep.variables import METRIC_LABELS, SweepSpec, _owner

__all__ = [
    "FigureJob",
    "draw_figure",
    "figure_jobs",
    "start_figures",
    "sweep_figures",
]


def _controller_color(name: str, index: int) -> str:
    from nnpid_cosim.analysis.figures import CONTROLLER_STYLES

    extra = ("tab:pink", "tab:olive", "tab:cyan", "tab:gray")
    return str(CONTROLLER_STYLES.get(name, {}).get("color", extra[index % len(extra)]))


@dataclass(frozen=True)
class FigureJob:
    """One figure of a sweep: the distribution of ``metric`` (``variable`` None) or
    ``metric`` against the swept ``variable``; ``name`` is its file name."""

    name: str
    metric: str
    variable: str | None = None


def figure_jobs(spec: SweepSpec) -> list[FigureJob]:
    """The figures of ``spec``, in the order their files are listed (:func:`sweep_figures`)."""
    jobs = [FigureJob(f"distribution_{m}.png", m) for m in spec.figure_metrics]
    for var in spec.swept:
        if not spec.is_numeric(var):
            continue
        safe = re.sub(r"[^A-Za-z0-9_-]+", "_", var)
        jobs += [FigureJob(f"{m}_vs_{safe}.png", m, var) for m in spec.figure_metrics]
    return jobs


def sweep_figures(
    rows: Sequence[Mapping[str, Any]],
    spec: SweepSpec,
    folder: str | os.PathLike,
    pool: Any = None,
) -> dict[str, Path]:
    """Distribution of each metric per controller, and each metric against each swept variable.

    Files (one row of panels per scenario, one column per joint of ``spec.joints``), for
    every metric of ``spec.figure_metrics``:

    - ``distribution_<metric>.png``: box plots (quartiles, whiskers at 1.5 IQR) over every
      run of each controller, all conditions pooled; finite values only, the count of
      undefined or diverged runs is printed above each box;
    - ``<metric>_vs_<variable>.png``: every run as a dot and, for a grid variable, the
      median per value as a line, per controller (a controller's setting: that controller
      only); log x axis for a log-uniform variable or values spanning over 100x.

    Parameters
    ----------
    rows : sequence of mappings
        The stored result rows of the sweep's runs.
    spec : SweepSpec
        The sweep.
    folder : path-like
        Where the files go (created).
    pool : WorkerPool, optional
        When its workers run (:attr:`~nnpid_cosim.experiments.sweep.engines.WorkerPool.
        running`), they draw the figures side by side; else (or for the figures of a worker
        that died) this process draws them.

    Returns
    -------
    dict
        File name -> path, in the order of :func:`figure_jobs`.
    """
    return start_figures(rows, spec, folder, pool)()


def start_figures(
    rows: Sequence[Mapping[str, Any]],
    spec: SweepSpec,
    folder: str | os.PathLike,
    pool: Any = None,
) -> Callable[[], dict[str, Path]]:
    """:func:`sweep_figures` in two steps: start drawing the figures on the pool's workers
    (when they run) and return at once; the function returned waits for them (drawing in
    this process what they did not) and returns the files. Without running workers it
    draws them all when called."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    jobs = figure_jobs(spec)
    rows = list(rows)
    futures = []
    if pool is not None and getattr(pool, "running", False) and len(jobs) > 1:
        executor = pool.executor()
        futures = [executor.submit(draw_figure, rows, spec, folder, job) for job in jobs]

    def collect() -> dict[str, Path]:
        files: dict[str, Path] = {}
        for i, job in enumerate(jobs):
            path = None
            if futures:
                with contextlib.suppress(BrokenProcessPool):  # its worker died: drawn here
                    path = futures[i].result()
            files[job.name] = path if path is not None else draw_figure(rows, spec, folder, job)
        return files

    return collect


def draw_figure(
    rows: Sequence[Mapping[str, Any]], spec: SweepSpec, folder: str | os.PathLike, job: FigureJob
) -> Path:
    """Draw the figure ``job`` of :func:`sweep_figures` from ``rows`` into ``folder``;
    returns its path (written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nnpid_cosim.analysis.figure_files import fixed_metadata

    grid = _Panels.of(rows, spec)
    fig, axes = plt.subplots(
        len(grid.scenarios), len(grid.joints), squeeze=False, constrained_layout=True,
        figsize=(3.2 * len(grid.joints) + 1.0, 2.8 * len(grid.scenarios) + 1.0),
    )  # fmt: skip
    path = Path(folder) / job.name
    try:
        if job.variable is None:
            _distribution(fig, axes, grid, spec, job.metric)
        else:
            _against(fig, axes, grid, spec, job.metric, job.variable, rows)
        fmt = path.suffix[1:] or "png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format=fmt, metadata=fixed_metadata(fmt))
    finally:
        plt.close(fig)
    return path


@dataclass
class _Panels:
    """The rows of a sweep by panel: (scenario, controller, joint) -> rows."""

    cells: dict[tuple[str, str, int], list[Mapping[str, Any]]]
    scenarios: list[str]
    controllers: list[str]
    joints: list[int]
    n_runs: int

    @classmethod
    def of(cls, rows: Sequence[Mapping[str, Any]], spec: SweepSpec) -> _Panels:
        cells: dict[tuple[str, str, int], list[Mapping[str, Any]]] = {}
        for r in rows:
            cells.setdefault((r["scenario"], r["controller"], int(r["joint"])), []).append(r)
        return cls(
            cells,
            [s for s in spec.scenarios if any(k[0] == s for k in cells)],
            [c for c in spec.controllers if any(k[1] == c for k in cells)],
            list(spec.joints),
            len({r["run_id"] for r in rows}),
        )


def _metric_values(sel: Sequence[Mapping[str, Any]], metric: str) -> np.ndarray:
    return np.array([np.nan if r["diverged"] else float(r[metric]) for r in sel], dtype=float)


def _distribution(fig: Any, axes: np.ndarray, grid: _Panels, spec: SweepSpec, metric: str) -> None:
    """Box plots of ``metric`` per controller, one panel per scenario and joint."""
    label = METRIC_LABELS[metric]
    fig.suptitle(f"{spec.name}: {label} per controller, all conditions pooled "
                 f"({grid.n_runs} runs of {spec.t_end:g} s)")  # fmt: skip
    controllers = grid.controllers
    positions = np.arange(1, len(controllers) + 1)
    for i, scen in enumerate(grid.scenarios):
        for k, joint in enumerate(grid.joints):
            ax = axes[i, k]
            values = [_metric_values(grid.cells.get((scen, c, joint), []), metric)
                      for c in controllers]  # fmt: skip
            finite = [v[np.isfinite(v)] for v in values]
            ax.boxplot([f if f.size else [np.nan] for f in finite], positions=positions,
                       widths=0.6)  # fmt: skip
            for p, v, f in zip(positions, values, finite, strict=True):
                if v.size > f.size:
                    ax.annotate(f"{v.size - f.size} n.s.", (p, 1.0), ha="center",
                                xycoords=("data", "axes fraction"), va="bottom",
                                fontsize=7, color="tab:red")  # fmt: skip
            ax.set_xticks(positions)
            ax.set_xticklabels([CONTROLLER_LABELS.get(c, c) for c in controllers],
                               rotation=30, ha="right", fontsize=7)  # fmt: skip
            ax.set_title(f"{scen}, joint {joint}", fontsize=9)
            if k == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.grid(True, axis="y", alpha=0.3)


def _against(
    fig: Any,
    axes: np.ndarray,
    grid: _Panels,
    spec: SweepSpec,
    metric: str,
    var: str,
    rows: Sequence[Mapping[str, Any]],
) -> None:
    """Every run's ``metric`` against the swept ``var`` (and the median per grid value)."""
    owner = _owner(var)
    ctrls = [c for c in grid.controllers if owner in (None, c)]
    xs = np.array([float(r[var]) for r in rows if r.get(var) is not None], dtype=float)
    log_x = (var in spec.random and spec.random[var][0] == "loguniform") or bool(
        xs.size and xs.min() > 0 and xs.max() / xs.min() > 100
    )
    label = METRIC_LABELS[metric]
    fig.suptitle(f"{spec.name}: {label} against {spec.variable_label(var)}")
    for i, scen in enumerate(grid.scenarios):
        for k, joint in enumerate(grid.joints):
            ax = axes[i, k]
            for ci, ctrl in enumerate(ctrls):
                sel = [r for r in grid.cells.get((scen, ctrl, joint), [])
                       if r.get(var) is not None]  # fmt: skip
                if sel:
                    _dots(ax, sel, spec, metric, var, _controller_color(ctrl, ci), ctrl)
            if log_x:
                ax.set_xscale("log")
            ax.set_title(f"{scen}, joint {joint}", fontsize=9)
            ax.set_xlabel(spec.variable_label(var), fontsize=8)
            if k == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        what = "dots: runs" + ("; lines: median per grid value" if var in spec.grid else "")
        fig.legend(handles, labels, loc="outside lower center", ncol=len(handles),
                   fontsize=8, title=what, title_fontsize=8)  # fmt: skip


def _dots(ax: Any, sel: Sequence[Mapping[str, Any]], spec: SweepSpec, metric: str, var: str,
          color: str, ctrl: str) -> None:  # fmt: skip
    """One controller's runs as dots and, for a grid variable, its median per value."""
    x = np.array([float(r[var]) for r in sel])
    y = _metric_values(sel, metric)
    ok = np.isfinite(y)
    ax.plot(x[ok], y[ok], "o", ms=3, alpha=0.5, color=color,
            label=CONTROLLER_LABELS.get(ctrl, ctrl))  # fmt: skip
    if var in spec.grid:
        grid_x = sorted(set(x.tolist()))
        med = [percentile(y[x == gx], 50) for gx in grid_x]
        ax.plot(grid_x, [m if math.isfinite(m) else np.nan for m in med], "-", color=color,
                lw=1.3)  # fmt: skip
