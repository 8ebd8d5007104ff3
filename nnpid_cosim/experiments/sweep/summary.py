"""The summary of a sweep folder: ``summary.csv``, ``summary_overall.csv`` and
``summary.md`` (:func:`write_summary`, :func:`summary_markdown`), and the figures.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from nnpid_cosim.analysis.atomic import atomic_write_text
from nnpid_cosim.analysis.tables import CONTROLLER_LABELS, METRIC_COLUMNS
from nnpid_cosim.experiments.sweep.expand import RunConfig, expand
from nnpid_cosim.experiments.sweep.figures import start_figures
from nnpid_cosim.experiments.sweep.stats import summarize_sweep
from nnpid_cosim.experiments.sweep.store import _store_for
from nnpid_cosim.experiments.sweep.variables import _METRICS, METRIC_LABELS, SweepSpec

__all__ = [
    "summary_markdown",
    "write_summary",
]


def _fmt(value: Any, spec: str = "{:.4g}") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if math.isinf(value):
            return "n.s."
        return spec.format(value)
    return str(value)


def _write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    import csv

    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            cells = []
            for c in columns:
                v = row.get(c)
                if v is None:
                    cells.append("")
                elif isinstance(v, float):
                    cells.append("inf" if math.isinf(v) else ("nan" if math.isnan(v) else repr(v)))
                else:
                    cells.append(str(v))
            writer.writerow(cells)
    os.replace(tmp, path)


def _spec_rows(table: Any, configs: Sequence[RunConfig]) -> list[dict[str, Any]]:
    """Result rows of the spec's runs (a store can hold runs of an earlier spec)."""
    if table is None:
        return []
    wanted = {c.run_id for c in configs}
    return [r for r in table.to_pylist() if r["run_id"] in wanted]


def summary_markdown(
    spec: SweepSpec,
    per_condition: list[dict[str, Any]],
    overall: list[dict[str, Any]],
    by: Sequence[str],
    counts: Mapping[str, int],
    failures: Sequence[Mapping[str, Any]] = (),
    notes: Sequence[str] = (),
) -> str:
    """The summary as Markdown: counts, then per metric the overall and per-condition tables."""
    lines = [f"# Sweep {spec.name}: summary", ""]
    if spec.description:
        lines += [spec.description, ""]
    for note in notes:
        lines += [f"> **Note:** {note}", ""]
    swept = (
        ", ".join(
            f"{spec.variable_label(v)} "
            + (
                f"in {list(spec.grid[v])}"
                if v in spec.grid
                else f"~ {spec.random[v][0]}{list(spec.random[v][1])}"
            )
            for v in spec.swept
        )
        or "nothing beyond the seeds"
    )
    fixed = ", ".join(f"{spec.variable_label(k)} = {v}" for k, v in spec.fixed.items())
    lines += [
        f"{counts['total']} runs in the spec: {counts['done']} stored ({counts['diverged']} "
        f"diverged), {counts['failed']} failed, {counts['missing']} not run. Controllers: "
        f"{', '.join(spec.controllers)}; scenarios: {', '.join(spec.scenarios)}; "
        f"{len(spec.seeds)} seeds; {spec.plant} plant, {spec.t_end:g} s per run. Swept: {swept}."
        + (f" Fixed: {fixed}." if fixed else "")
        + (f" Random draws: {spec.samples} (seed {spec.random_seed})." if spec.random else ""),
        "",
        "Statistics over the runs of each cell: median, 5th and 95th percentile (linear "
        "interpolation, numpy's default) and worst case (the maximum; larger is worse for "
        "every metric). A value that is undefined (never settled, threshold never reached) "
        "or comes from a diverged run counts as worse than any number and prints as n.s.; "
        "the last columns count them. Metric definitions: docs/architecture.md section 6.",
        "",
    ]
    cond_cols = [c for c in by if c not in ("controller", "scenario", "joint")]
    for metric in _METRICS:
        fmt = METRIC_COLUMNS[metric][1]
        lines += [f"## {METRIC_LABELS[metric]}", ""]
        for title, rows, cols in (
            ("All conditions pooled", overall, []),
            ("Per condition", per_condition, cond_cols),
        ):
            sel = [r for r in rows if r["metric"] == metric]
            if not sel or (title == "Per condition" and not cond_cols):
                continue
            lines += [f"### {title}", ""]
            head = [
                "controller",
                "scenario",
                *[spec.variable_label(c) for c in cols],
                "joint",
                "n",
                "median",
                "p5",
                "p95",
                "worst",
                "n.s.",
                "diverged",
            ]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "|".join(["---"] * (3 + len(cols)) + ["---:"] * 7) + "|")
            for r in sel:
                cells = [CONTROLLER_LABELS.get(r["controller"], r["controller"]), r["scenario"]]
                cells += [_fmt(r[c]) for c in cols] + [str(r["joint"]), str(r["n"])]
                cells += [_fmt(r[k], fmt) for k in ("median", "p5", "p95", "worst")]
                cells += [str(r["n_undefined"]), str(r["n_diverged"])]
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    if failures:
        lines += [
            "## Failed runs",
            "",
            "| run id | controller | scenario | seed | error |",
            "|---|---|---|---:|---|",
        ]
        for f in failures:
            error = str(f["error"]).replace("|", "\\|").replace("\n", " ")[:200]
            lines.append(
                f"| {f['run_id']} | {f['controller']} | {f['scenario']} | {f['seed']} | {error} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_summary(
    out_dir: str | os.PathLike,
    spec: SweepSpec,
    configs: Sequence[RunConfig] | None = None,
    pool: Any = None,
) -> dict[str, Path]:
    """Write ``summary.csv``, ``summary_overall.csv``, ``summary.md`` and the figures.

    Parameters
    ----------
    out_dir : path-like
        The sweep's folder.
    spec : SweepSpec
        The sweep (its runs are summarised; other runs in the store are ignored).
    configs : sequence of RunConfig, optional
        ``expand(spec)``, if already at hand.
    pool : WorkerPool, optional
        The sweep's workers, when they still run: they draw the figures side by side
        (:func:`~nnpid_cosim.experiments.sweep.figures.start_figures`) while this process
        writes the tables; the same files.

    Returns
    -------
    dict
        Name -> path of every file written.
    """
    root = Path(out_dir)
    configs = expand(spec) if configs is None else configs
    store = _store_for(root, spec)
    rows = _spec_rows(store.read_results(), configs)
    failures_table = store.read_failures()
    done = {r["run_id"] for r in rows}
    latest: dict[str, dict[str, Any]] = {}
    for f in _spec_rows(failures_table, configs):
        if f["run_id"] not in done:
            if f["run_id"] not in latest or f["finished_at"] >= latest[f["run_id"]]["finished_at"]:
                latest[f["run_id"]] = f
    failures = sorted(latest.values(), key=lambda f: f["run_id"])
    figures = None
    if rows:  # the workers draw the figures while this process writes the tables
        # the rows in the spec's order: the store's order is the order the runs finished in,
        # and the figures draw the runs in the order given (overlapping markers, bytes)
        order = {c.run_id: i for i, c in enumerate(configs)}
        ordered = sorted(rows, key=lambda r: order[r["run_id"]])
        figures = start_figures(ordered, spec, root / "figures", pool)
    by = ["controller", "scenario", *spec.swept, "joint"]
    per_condition = summarize_sweep(rows, by)
    overall = summarize_sweep(rows, ["controller", "scenario", "joint"])
    stat_cols = ["metric", "n", "median", "p5", "p95", "worst", "n_undefined", "n_diverged"]
    files = {
        "summary.csv": root / "summary.csv",
        "summary_overall.csv": root / "summary_overall.csv",
        "summary.md": root / "summary.md",
    }
    _write_csv(files["summary.csv"], per_condition, [*by, *stat_cols])
    _write_csv(
        files["summary_overall.csv"], overall, ["controller", "scenario", "joint", *stat_cols]
    )
    diverged = len({r["run_id"] for r in rows if r["status"] == "diverged"})
    counts = {
        "total": len(configs),
        "done": len(done),
        "diverged": diverged,
        "failed": len(failures),
        "missing": len(configs) - len(done) - len(failures),
    }
    versions = Counter(r["code_version"] for r in rows if r["joint"] == 1)
    notes = []
    if len(versions) > 1:
        listed = ", ".join(f"{v} ({n} runs)" for v, n in versions.most_common())
        notes.append(
            f"the stored runs were computed by {len(versions)} different code versions "
            f"({listed}); results of different code can differ. Run the sweep into a new "
            "folder for results of one version."
        )
    text = summary_markdown(spec, per_condition, overall, by, counts, failures, notes)
    atomic_write_text(files["summary.md"], text)
    if figures is not None:
        files.update(figures())
    return files
