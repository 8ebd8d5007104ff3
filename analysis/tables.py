"""Markdown tables from a metrics table: the paper's Table 1 beside ours, and per scenario.

The input is the metrics table of docs/architecture.md section 7 (``metrics.csv``): one row per
scenario x controller x plant x joint x seed with the columns :data:`COLUMNS`. Angles are in
degrees, times in s, the overshoot in %, ``max_abs_u_V`` in V and ``saturated_frac`` is a
fraction of the run's duration. Joints are numbered 1 to 4 as in the paper (joint 2 is the
shoulder, which carries the largest gravity load).

Statistics over seeds
    For every cell the table shows the median over seeds and its bootstrap 95 % confidence
    interval in brackets (percentile method, 10,000 resamples, seeded by the cell:
    :func:`nnpid_cosim.analysis.statistics.bootstrap_median_ci`); a controller run on one
    seed only (a fixed-gain PID without noise, the same on every seed) shows its single value.
    :class:`Summary` also keeps the worst case (the maximum: larger is worse for every metric
    here). A metric that is NaN (a response that never settles, or never reaches the band) or
    that comes from a diverged run counts as +inf, i.e. as worse than any number: a median or
    bound that is +inf prints as ``n.s.`` (not settled) and the number of such seeds is given
    beside it.

Examples
--------
>>> rows = [dict(scenario="max-load", controller="pid", plant="analytical", joint=2, seed=s,
...              e_ss_deg=0.1 * s, peak_time_s=1.0, settling_time_s=2.0, overshoot_pct=10.0,
...              rise_time_s=0.5, iae_deg_s=3.0, max_abs_u_V=5.0, saturated_frac=0.2,
...              diverged=False) for s in (1, 2, 3)]
>>> s = summarize(rows, "e_ss_deg", scenario="max-load", controller="pid", joint=2)
>>> round(s.median, 3), round(s.worst, 3), s.n, round(s.ci_low, 3), round(s.ci_high, 3)
(0.2, 0.3, 3, 0.1, 0.3)
"""

from __future__ import annotations

import math
import operator
import os
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .atomic import atomic_write_text
from .metrics_table import COLUMNS, METRIC_COLUMNS, load_metrics
from .statistics import bootstrap_median_ci

__all__ = [
    "COLUMNS",
    "METRIC_COLUMNS",
    "PAPER_TABLE1",
    "CONTROLLER_LABELS",
    "Summary",
    "load_metrics",
    "summarize",
    "table1_markdown",
    "scenario_tables_markdown",
    "build_table1",
]

#: The paper's Table 1 (maximum load, joint 2) as printed: e_ss (deg), Tp (s), Ts (s), %OS.
_PAPER_TABLE1_TEXT: dict[str, tuple[str, str, str, str]] = {
    "nnpid-ac": ("0.05", "0.44", "0.63", "15.50"),
    "ckf-nnpid": ("0.53", "0.60", "2.6", "34.45"),
    "nnpid": ("3.13", "0.51", "1.29", "22.85"),
    "pid": ("0.33", "1.25", "3.02", "11.30"),
}

_TABLE1_METRICS = ("e_ss_deg", "peak_time_s", "settling_time_s", "overshoot_pct")

#: The paper's Table 1 (maximum load, joint 2): e_ss (deg), Tp (s), Ts (s), %OS (%).
PAPER_TABLE1: dict[str, dict[str, float]] = {
    ctrl: {col: float(v) for col, v in zip(_TABLE1_METRICS, values, strict=True)}
    for ctrl, values in _PAPER_TABLE1_TEXT.items()
}

#: Display names of the registered controllers, in the order the tables list them.
CONTROLLER_LABELS: dict[str, str] = {
    "nnpid-ac": "NNPID-AC",
    "ckf-nnpid": "Hybrid CKF-NNPID",
    "nnpid": "NNPID",
    "pid": "PID",
    "pid-tuned": "PID (tuned)",
    "pid-search": "PID (searched)",
    "nnpid-ac-stroud": "NNPID-AC (Stroud 5th-degree ablation)",
}

_T_MIN_NOTE = (
    "T_min: the minimum time for all four joints to move from rest at q0 to rest exactly at "
    "q_ref with |u| <= 5 V (an optimal control problem on the plant model, "
    "nnpid_cosim.analysis.physical_limit). Ts / T_min below 1 is possible: the 2 % band is "
    "entered before the exact arrival, and one joint alone can be faster than the slowest."
)


@dataclass(frozen=True)
class Summary:
    """Median and worst case of one metric over seeds.

    Attributes
    ----------
    median, worst : float
        Median and maximum over seeds, NaN and diverged runs counted as +inf (metric units).
    n : int
        Number of seeds (rows) summarised.
    n_missing : int
        Number of seeds whose value was NaN (not settled, threshold never reached).
    n_diverged : int
        Number of seeds whose run diverged.
    ci_low, ci_high : float
        Bootstrap 95 % confidence interval of the median (metric units; both equal to the
        value for one seed, NaN without rows).
    """

    median: float
    worst: float
    n: int
    n_missing: int = 0
    n_diverged: int = 0
    ci_low: float = float("nan")
    ci_high: float = float("nan")


# --------------------------------------------------------------------------------------------
# input
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------


def _select(rows: Sequence[Mapping[str, object]], **where: object) -> list[Mapping[str, object]]:
    """The rows whose entries equal every ``where`` value that is not None (one itemgetter
    per call: the tables and claims.md select 10,000 cells from 37,000 rows)."""
    keys = [k for k, v in where.items() if v is not None]
    if not keys:
        return list(rows)
    get = operator.itemgetter(*keys)
    target = where[keys[0]] if len(keys) == 1 else tuple(where[k] for k in keys)
    return [r for r in rows if get(r) == target]


def summarize(
    rows: Sequence[Mapping[str, object]],
    column: str,
    *,
    scenario: str,
    controller: str,
    joint: int,
    plant: str | None = None,
) -> Summary:
    """Median and worst case over seeds of one metric column.

    Parameters
    ----------
    rows : sequence of mappings
        Rows as returned by :func:`load_metrics`.
    column : str
        A key of :data:`METRIC_COLUMNS`.
    scenario, controller : str
        The selection.
    joint : int
        Joint number, 1 to 4.
    plant : str, optional
        Restrict to one plant (``"analytical"`` or ``"fmu"``); default all rows.

    Returns
    -------
    Summary
        NaN median and worst (``n = 0``) when no row matches. The interval's resampling is
        seeded by the selection (scenario, controller, joint, column), so a cell's interval
        does not depend on the other cells, and it resamples the runs in seed order, so it
        does not depend on the order of ``rows`` either.
    """
    if column not in METRIC_COLUMNS:
        raise ValueError(
            f"unknown metric column {column!r}; expected one of {list(METRIC_COLUMNS)}"
        )
    sel = _select(rows, scenario=scenario, controller=controller, joint=joint, plant=plant)
    # the resampling draws indices: order the sample by seed (and plant) so that the interval
    # does not depend on the order the runs finished in (a parallel run's rows)
    sel = sorted(sel, key=lambda r: (int(r.get("seed", 0)), str(r.get("plant", ""))))  # type: ignore[call-overload]
    if not sel:
        return Summary(float("nan"), float("nan"), 0, 0)
    diverged = np.array([bool(r["diverged"]) for r in sel])
    values = np.array([float(r[column]) for r in sel], dtype=float)  # type: ignore[arg-type]
    missing = ~np.isfinite(values) & ~diverged
    values[missing | diverged] = math.inf
    ordered = np.sort(values)
    n = ordered.size
    mid = n // 2
    if n % 2:
        median = float(ordered[mid])
    else:
        a, b = ordered[mid - 1], ordered[mid]
        median = math.inf if math.isinf(b) else float(0.5 * (a + b))
    seed = zlib.crc32(f"{scenario}|{controller}|{joint}|{column}".encode())
    ci = bootstrap_median_ci(values, seed=seed)
    return Summary(median, float(ordered[-1]), n, int(np.sum(missing)), int(np.sum(diverged)),
                   ci.low, ci.high)  # fmt: skip


def _fmt(value: float, spec: str) -> str:
    if math.isnan(value):
        return "-"
    if math.isinf(value):
        return "n.s."  # not settled / never reached / diverged: worse than any number
    return spec.format(value)


def _cell(summary: Summary, spec: str) -> str:
    if summary.n == 0:
        return "-"
    text = _fmt(summary.median, spec)
    if summary.n > 1 and not math.isinf(summary.ci_low):  # [n.s., n.s.] says nothing more
        text += f" [{_fmt(summary.ci_low, spec)}, {_fmt(summary.ci_high, spec)}]"
    if summary.n_missing:
        text += f" [{summary.n_missing}/{summary.n} n.s.]"
    if summary.n_diverged:
        text += f" [{summary.n_diverged}/{summary.n} diverged]"
    return text


def _controllers(rows: Sequence[Mapping[str, object]]) -> list[str]:
    present = {str(r["controller"]) for r in rows}
    known = [c for c in CONTROLLER_LABELS if c in present]
    return known + sorted(present - set(CONTROLLER_LABELS))


def _label(controller: str) -> str:
    return CONTROLLER_LABELS.get(controller, controller)


def _seeds_text(rows: Sequence[Mapping[str, object]]) -> str:
    seeds = sorted({int(r["seed"]) for r in rows})  # type: ignore[call-overload]
    if not seeds:
        return "no seeds"
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} seeds)"
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _plants(rows: Sequence[Mapping[str, object]], plant: str | None) -> list[str]:
    if plant is not None:
        return [plant]
    return sorted({str(r["plant"]) for r in rows})


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------


def table1_markdown(
    source: str | os.PathLike[str] | Iterable[Mapping[str, object]],
    *,
    scenario: str = "max-load",
    joint: int = 2,
    plant: str | None = None,
    t_min: Mapping[str, float] | None = None,
) -> str:
    """The paper's Table 1 (maximum load, joint 2) beside ours, as Markdown.

    One row per controller: the paper's e_ss (deg), Tp (s), Ts (s) and %OS next to our
    median over seeds and, in brackets, its bootstrap 95 % confidence interval. With
    ``t_min`` (s, per scenario, from :mod:`nnpid_cosim.analysis.physical_limit`) a column
    gives our median Ts / T_min.

    Parameters
    ----------
    source : path or iterable of mappings
        The metrics table (see :func:`load_metrics`).
    scenario : str
        Scenario of the comparison (the paper's: ``"max-load"``).
    joint : int
        Joint number, 1 to 4 (the paper's: 2).
    plant : str, optional
        One plant only; default: one table per plant present.
    t_min : mapping of str to float, optional
        Minimum move time T_min (s) per scenario.
    """
    rows = load_metrics(source)
    lines: list[str] = []
    for plant_name in _plants(rows, plant):
        sel = _select(rows, scenario=scenario, joint=joint, plant=plant_name)
        lines.append(f"### Table 1: {scenario}, joint {joint} ({plant_name} plant)")
        lines.append("")
        lines.append(
            f"Paper = the paper's Table 1; ours = median over {_seeds_text(sel)} [bootstrap 95 % "
            "confidence interval of the median; none for a controller run once because it does "
            "not depend on the seed]; n.s. = not settled within the run."
        )
        lines.append("")
        head = ["controller"]
        for col in _TABLE1_METRICS:
            name = METRIC_COLUMNS[col][0]
            head += [f"{name} paper", f"{name} ours"]
        tmin = None if t_min is None else t_min.get(scenario)
        if tmin is not None:
            head.append(f"Ts / T_min (T_min = {tmin:.3f} s)")
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|")
        controllers = [c for c in PAPER_TABLE1] + [
            c for c in _controllers(sel) if c not in PAPER_TABLE1
        ]
        for ctrl in controllers:
            cells = [_label(ctrl)]
            ts_median = math.nan
            paper = _PAPER_TABLE1_TEXT.get(ctrl, ("-",) * len(_TABLE1_METRICS))
            for col, paper_text in zip(_TABLE1_METRICS, paper, strict=True):
                spec = METRIC_COLUMNS[col][1]
                cells.append(paper_text)
                s = summarize(
                    sel, col, scenario=scenario, controller=ctrl, joint=joint, plant=plant_name
                )
                cells.append(_cell(s, spec))
                if col == "settling_time_s":
                    ts_median = s.median
            if tmin is not None:
                cells.append(_fmt(ts_median / tmin, "{:.2f}"))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def scenario_tables_markdown(
    source: str | os.PathLike[str] | Iterable[Mapping[str, object]],
    *,
    plant: str | None = None,
    t_min: Mapping[str, float] | None = None,
) -> str:
    """Every scenario and joint: all metrics, median over seeds [95 % CI], as Markdown.

    Parameters
    ----------
    source : path or iterable of mappings
        The metrics table (see :func:`load_metrics`).
    plant : str, optional
        One plant only; default: every plant present.
    t_min : mapping of str to float, optional
        Minimum move time T_min (s) per scenario; adds a Ts / T_min column.
    """
    rows = load_metrics(source)
    lines: list[str] = []
    scenario_order = ("no-load", "disturbance", "max-load", "sensor-noise", "small-step",
                      "point-to-point", "sine-tracking", "payload-change")  # fmt: skip
    for plant_name in _plants(rows, plant):
        prows = _select(rows, plant=plant_name)
        present = {str(r["scenario"]) for r in prows}
        scenarios = [s for s in scenario_order if s in present] + sorted(
            present - set(scenario_order)
        )
        for scenario in scenarios:
            srows = _select(prows, scenario=scenario)
            tmin = None if t_min is None else t_min.get(scenario)
            title = f"### {scenario} ({plant_name} plant)"
            if tmin is not None:
                title += f", T_min = {tmin:.3f} s"
            lines += [
                title,
                "",
                f"Median over {_seeds_text(srows)} [bootstrap 95 % confidence interval].",
                "",
            ]
            for joint in sorted({int(r["joint"]) for r in srows}):  # type: ignore[call-overload]
                head = ["joint " + str(joint)] + [h for h, _ in METRIC_COLUMNS.values()]
                if tmin is not None:
                    head.append("Ts / T_min")
                lines.append("| " + " | ".join(head) + " |")
                lines.append("|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|")
                for ctrl in _controllers(srows):
                    crows = _select(srows, controller=ctrl, joint=joint)  # scanned once
                    stats = {
                        col: summarize(
                            crows,
                            col,
                            scenario=scenario,
                            controller=ctrl,
                            joint=joint,
                            plant=plant_name,
                        )  # fmt: skip
                        for col in METRIC_COLUMNS
                    }
                    cells = [_label(ctrl)]
                    cells += [_cell(stats[col], spec) for col, (_, spec) in METRIC_COLUMNS.items()]
                    if tmin is not None:
                        cells.append(_fmt(stats["settling_time_s"].median / tmin, "{:.2f}"))
                    lines.append("| " + " | ".join(cells) + " |")
                lines.append("")
    return "\n".join(lines)


def build_table1(
    source: str | os.PathLike[str] | Iterable[Mapping[str, object]],
    path: str | os.PathLike[str] | None = None,
    *,
    t_min: Mapping[str, float] | None = None,
) -> str:
    """The whole ``table1.md``: the paper's Table 1 beside ours, then every scenario and joint.

    Parameters
    ----------
    source : path or iterable of mappings
        The metrics table (see :func:`load_metrics`).
    path : path, optional
        Where to write the Markdown (UTF-8, atomically); default: only return it.
    t_min : mapping of str to float, optional
        Minimum move time T_min (s) per scenario.

    Returns
    -------
    str
        The Markdown text.
    """
    rows = load_metrics(source)
    parts = [
        "# Table 1: step-response characteristics",
        "",
        "e_ss: steady-state error (deg, mean over the last 0.5 s); Tp: peak time (s; the first "
        "entry into the 2 % band when there is no overshoot); Ts: 2 % settling time (s); %OS: "
        "percent overshoot; Tr: 10-90 % rise time (s); IAE: integral of the absolute error "
        "(deg s); max abs u: peak drive command (V); saturated: fraction of the run at the "
        "5 V limit. Definitions: docs/architecture.md section 6.",
        "",
        *([_T_MIN_NOTE, ""] if t_min else []),
        "## The paper's Table 1 beside ours",
        "",
        table1_markdown(rows, t_min=t_min),
        "## Every scenario and joint",
        "",
        scenario_tables_markdown(rows, t_min=t_min),
    ]
    text = "\n".join(parts).rstrip() + "\n"
    if path is not None:
        atomic_write_text(path, text)
    return text
