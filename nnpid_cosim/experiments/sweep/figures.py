"""The figures of a sweep (:func:`sweep_figures`): each metric's distribution per
controller, and each metric against each swept variable.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.analysis.atomic import atomic_path
from nnpid_cosim.analysis.tables import CONTROLLER_LABELS
from nnpid_cosim.experiments.sweep.stats import percentile
from nnpid_cosim.experiments.sweep.variables import METRIC_LABELS, SweepSpec, _owner

__all__ = [
    "sweep_figures",
]


def _controller_color(name: str, index: int) -> str:
    from nnpid_cosim.analysis.figures import CONTROLLER_STYLES

    extra = ("tab:pink", "tab:olive", "tab:cyan", "tab:gray")
    return str(CONTROLLER_STYLES.get(name, {}).get("color", extra[index % len(extra)]))


def sweep_figures(
    rows: Sequence[Mapping[str, Any]], spec: SweepSpec, folder: str | os.PathLike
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

    Returns
    -------
    dict
        File name -> path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cells: dict[tuple[str, str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["scenario"], r["controller"], int(r["joint"])), []).append(r)
    scenarios = [s for s in spec.scenarios if any(k[0] == s for k in cells)]
    controllers = [c for c in spec.controllers if any(k[1] == c for k in cells)]
    joints = list(spec.joints)
    n_runs = len({r["run_id"] for r in rows})
    files: dict[str, Path] = {}

    def metric_values(sel: Sequence[Mapping[str, Any]], metric: str) -> np.ndarray:
        return np.array([np.nan if r["diverged"] else float(r[metric]) for r in sel], dtype=float)

    def panels(title: str) -> tuple[Any, np.ndarray]:
        fig, axes = plt.subplots(
            len(scenarios), len(joints), squeeze=False, constrained_layout=True,
            figsize=(3.2 * len(joints) + 1.0, 2.8 * len(scenarios) + 1.0),
        )  # fmt: skip
        fig.suptitle(title)
        return fig, axes

    def save(fig: Any, name: str) -> None:
        try:
            with atomic_path(folder / name) as tmp:
                fig.savefig(tmp, dpi=110, format=Path(name).suffix[1:] or "png")
        finally:
            plt.close(fig)
        files[name] = folder / name

    for metric in spec.figure_metrics:
        label = METRIC_LABELS[metric]
        fig, axes = panels(f"{spec.name}: {label} per controller, all conditions pooled "
                           f"({n_runs} runs of {spec.t_end:g} s)")  # fmt: skip
        positions = np.arange(1, len(controllers) + 1)
        for i, scen in enumerate(scenarios):
            for k, joint in enumerate(joints):
                ax = axes[i, k]
                values = [metric_values(cells.get((scen, c, joint), []), metric)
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
        save(fig, f"distribution_{metric}.png")

    for var in spec.swept:
        if not spec.is_numeric(var):
            continue
        owner = _owner(var)
        ctrls = [c for c in controllers if owner in (None, c)]
        xs = np.array([float(r[var]) for r in rows if r.get(var) is not None], dtype=float)
        log_x = (var in spec.random and spec.random[var][0] == "loguniform") or bool(
            xs.size and xs.min() > 0 and xs.max() / xs.min() > 100
        )
        for metric in spec.figure_metrics:
            label = METRIC_LABELS[metric]
            fig, axes = panels(f"{spec.name}: {label} against {spec.variable_label(var)}")
            for i, scen in enumerate(scenarios):
                for k, joint in enumerate(joints):
                    ax = axes[i, k]
                    for ci, ctrl in enumerate(ctrls):
                        sel = [r for r in cells.get((scen, ctrl, joint), [])
                               if r.get(var) is not None]  # fmt: skip
                        if not sel:
                            continue
                        x = np.array([float(r[var]) for r in sel])
                        y = metric_values(sel, metric)
                        color = _controller_color(ctrl, ci)
                        ok = np.isfinite(y)
                        ax.plot(x[ok], y[ok], "o", ms=3, alpha=0.5, color=color,
                                label=CONTROLLER_LABELS.get(ctrl, ctrl))  # fmt: skip
                        if var in spec.grid:
                            grid_x = sorted(set(x.tolist()))
                            med = [percentile(y[x == gx], 50) for gx in grid_x]
                            ax.plot(grid_x, [m if math.isfinite(m) else np.nan for m in med],
                                    "-", color=color, lw=1.3)  # fmt: skip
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
            save(fig, f"{metric}_vs_{re.sub(r'[^A-Za-z0-9_-]+', '_', var)}.png")
    return files
