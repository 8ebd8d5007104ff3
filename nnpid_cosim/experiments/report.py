"""Everything ``nnpid-cosim reproduce`` writes from a finished campaign, and ``report.md``.

From ``DIR/metrics.csv`` (and the variants' store in ``DIR/ablations/``):

- ``table1.md``: the paper's Table 1 beside ours and every scenario and joint, medians with
  bootstrap 95 % intervals (:mod:`nnpid_cosim.analysis.tables`);
- ``comparisons.csv``: NNPID-AC paired against each baseline
  (:func:`nnpid_cosim.analysis.statistics.comparison_rows`);
- ``ablations/metrics.csv`` and ``ablations/comparisons.csv``: the NNPID-AC variants of
  :mod:`nnpid_cosim.experiments.ablations`, named in the ``controller`` column, and NNPID-AC
  against each;
- ``claims.md``, ``claims.json``: a verdict per claim (:mod:`nnpid_cosim.analysis.claims`);
- ``ablations.md`` (with ``--ablations``): each variant against NNPID-AC and the divergence of
  any variant (when and how, from its traces);
- ``figures/``: per scenario the angles, errors and drive commands, and the learned gains
  at maximum load, PNG and PDF (:mod:`nnpid_cosim.analysis.figures`);
- ``report.md``: what was run and links to all of the above.
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.analysis.atomic import atomic_path, atomic_write_text
from nnpid_cosim.analysis.claims import evaluate_claims
from nnpid_cosim.analysis.claims_report import write_claims
from nnpid_cosim.analysis.statistics import COMPARISON_COLUMNS, comparison_rows
from nnpid_cosim.analysis.tables import (
    COLUMNS,
    CONTROLLER_LABELS,
    METRIC_COLUMNS,
    build_table1,
    load_metrics,
)
from nnpid_cosim.experiments.report_settings import pair_outputs, task_lengths
from nnpid_cosim.experiments.warm_start import warm_start_comparisons

__all__ = [
    "DIVERGENCE_THRESHOLD_DEG",
    "GAINS_SCENARIO",
    "LEARNING_SCENARIO",
    "write_outputs",
    "write_comparisons",
    "variant_metrics",
    "divergence_report",
]

#: A run whose error |r - q| exceeds this on any joint (deg) counts as diverged from the
#: task in the ablation report (the arm has left its working range).
DIVERGENCE_THRESHOLD_DEG: float = 90.0

#: The scenario of the learned-gains figure (the paper's Table 1).
GAINS_SCENARIO: str = "max-load"

#: The task of the learning-curve figure (the IAE per move).
LEARNING_SCENARIO: str = "repeated-steps"

_LEARNERS = ("nnpid", "ckf-nnpid", "nnpid-ac", "nnpid-ac-stroud")


def _fmt(value: object) -> object:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return value


def write_comparisons(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write comparison rows with exactly the columns :data:`COMPARISON_COLUMNS`."""
    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COMPARISON_COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _fmt(row[k]) for k in COMPARISON_COLUMNS})
    return path


def variant_metrics(
    root: Path, configs: Sequence[Any], names: Mapping[str, str]
) -> list[dict[str, object]]:
    """The stored rows of the variants' runs (in the store at ``root``), with the variant's
    name as ``controller``; also written to ``root/metrics.csv`` (the columns of
    ``metrics.csv``)."""
    from nnpid_cosim.experiments.sweep.store import ResultStore

    stored = ResultStore(root).rows_of([c.run_id for c in configs])
    rows = []
    for row in stored:
        if row.get("status") == "failed":
            continue
        out = {k: row.get(k, float("nan")) for k in COLUMNS}
        out["controller"] = names[row["run_id"]]
        out["diverged"] = bool(row.get("diverged", row.get("status") == "diverged"))
        rows.append(out)
    with (
        atomic_path(root / "metrics.csv") as tmp,
        tmp.open("w", newline="", encoding="utf-8") as fh,
    ):
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _fmt(v) for k, v in row.items()})
    return load_metrics(rows)


def divergence_report(
    traces: Mapping[int, Mapping[str, np.ndarray]],
    *,
    threshold_deg: float = DIVERGENCE_THRESHOLD_DEG,
) -> dict[str, Any]:
    """When and how the runs of one variant in one scenario leave the task.

    Parameters
    ----------
    traces : mapping
        seed -> trace (``t`` s, ``r``, ``q`` rad, ``u`` V; :func:`nnpid_cosim.traces.read_trace`).
    threshold_deg : float
        |r - q| (deg) on any joint beyond which a run counts as diverged.

    Returns
    -------
    dict
        ``n``, ``n_diverged``; over the diverged runs the earliest, median and latest first
        crossing (s), the joint that crossed first most often, and the median final |r - q|
        (deg, worst joint); ``final_error_deg`` of all runs (median, max).
    """
    first, joints, finals = [], [], []
    for trace in traces.values():
        err = np.degrees(np.abs(np.asarray(trace["r"]) - np.asarray(trace["q"])))
        worst = np.where(np.isfinite(err), err, np.inf)
        finals.append(float(np.max(worst[-1])))
        over = np.flatnonzero(np.max(worst, axis=1) > threshold_deg)
        if over.size:
            k = int(over[0])
            first.append(float(trace["t"][k]))
            joints.append(int(np.argmax(worst[k])) + 1)
    report: dict[str, Any] = {
        "n": len(traces),
        "n_diverged": len(first),
        "threshold_deg": threshold_deg,
        "final_error_deg_median": float(np.median(finals)) if finals else math.nan,
        "final_error_deg_max": float(np.max(finals)) if finals else math.nan,
    }
    if first:
        report.update(
            first_crossing_s_min=float(np.min(first)),
            first_crossing_s_median=float(np.median(first)),
            first_crossing_s_max=float(np.max(first)),
            first_joint=int(np.bincount(joints).argmax()),
        )
    return report


def _ablations_markdown(
    variant_rows: Sequence[Mapping[str, Any]],
    variant_comparisons: Sequence[Mapping[str, Any]],
    divergence: Mapping[tuple[str, str], Mapping[str, Any]],
    pool: Sequence[Mapping[str, Any]],
) -> str:
    from nnpid_cosim.analysis.claims_report import _median_text  # the cell format of claims.md
    from nnpid_cosim.experiments.ablations import VARIANTS

    lines = [
        "# Ablations: NNPID-AC with one thing changed",
        "",
        "Each variant is the registered NNPID-AC with the settings below replaced, on the same "
        "seeds; diff = NNPID-AC - variant, Wilcoxon signed-rank test, Holm-corrected within "
        "each scenario and metric. `better` = the registered NNPID-AC is significantly better "
        "than the variant. A verdict says that a difference is consistent over the seeds, not "
        "that it is large: read it with the medians (H = 1 against the registered H = 1.001, "
        "for example, differs by amounts far below the printed digits).",
        "",
    ]
    names = [n for n in VARIANTS if any(r["controller"] == n for r in variant_rows)]
    scenarios = sorted({str(r["scenario"]) for r in variant_rows})
    for name in names:
        v = VARIANTS[name]
        lines += [f"## {name}", "", f"{v.description}. Settings replaced: `{v.options}`.", ""]
        rows = [r for r in variant_comparisons if r["baseline"] == name]
        lines += ["| scenario | NNPID-AC better | variant better | indistinguishable |",
                  "|---|---:|---:|---:|"]  # fmt: skip
        for s in scenarios:
            sel = [r for r in rows if r["scenario"] == s]
            if not sel:
                continue
            c = {k: sum(r["verdict"] == k for r in sel) for k in ("better", "worse",
                                                                  "indistinguishable")}  # fmt: skip
            lines.append(f"| {s} | {c['better']} | {c['worse']} | {c['indistinguishable']} |")
        lines += [
            "",
            "Joint 2, medians [95 % CI]:",
            "",
            "| scenario | metric | NNPID-AC | variant | verdict |",
            "|---|---|---:|---:|---|",
        ]
        for s in scenarios:
            for m in ("e_ss_deg", "settling_time_s", "overshoot_pct", "iae_deg_s"):
                sel = [r for r in rows if r["scenario"] == s and int(r["joint"]) == 2
                       and r["metric"] == m]  # fmt: skip
                if not sel:
                    continue
                lines.append(
                    f"| {s} | {METRIC_COLUMNS[m][0]} | {_median_text(pool, 'nnpid-ac', s, 2, m)} "
                    f"| {_median_text(pool, name, s, 2, m)} | {sel[0]['verdict']} |"
                )
        lines.append("")
        for s in scenarios:
            d = divergence.get((name, s))
            if not d:
                continue
            n_div = sum(
                bool(r["diverged"]) for r in variant_rows
                if r["controller"] == name and r["scenario"] == s and int(r["joint"]) == 1
            )  # fmt: skip
            text = (f"- {s}: {d['n_diverged']}/{d['n']} runs leave the task (|r - q| > "
                    f"{d['threshold_deg']:g} deg on some joint); {n_div} stopped by the weight "
                    f"check; final worst-joint error median {d['final_error_deg_median']:.1f} "
                    f"deg, max {d['final_error_deg_max']:.1f} deg")  # fmt: skip
            if d["n_diverged"]:
                text += (f"; first crossing at {d['first_crossing_s_min']:.3f}-"
                         f"{d['first_crossing_s_max']:.3f} s (median "
                         f"{d['first_crossing_s_median']:.3f} s), most often joint "
                         f"{d['first_joint']}")  # fmt: skip
            lines.append(text + ".")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _figure_jobs(root: Path, rows, configs, scenarios, seeds, controllers, event_times,
                 plant, fmu_path, t_end) -> list[Any]:  # fmt: skip
    """The report's figures: each scenario's (the first seed's traces), the learning
    curves, the learned gains."""
    from nnpid_cosim.experiments.report_figures import FigureJob
    from nnpid_cosim.experiments.sweep import trace_path

    figures = root / "figures"
    figures.mkdir(exist_ok=True)
    figure_jobs = []
    for name in scenarios:
        trace_files = {}
        for config in configs:
            if config.scenario != name or config.seed not in (seeds[0],):
                continue
            path = trace_path(root, config)
            if path.exists():
                trace_files[config.controller] = str(path)
        if trace_files:
            figure_jobs.append(FigureJob("scenario", name, str(figures), trace_files=trace_files,
                                         disturbance_time=event_times.get(name)))  # fmt: skip
    if LEARNING_SCENARIO in scenarios and any(r["scenario"] == LEARNING_SCENARIO for r in rows):
        figure_jobs.append(FigureJob("learning", LEARNING_SCENARIO, str(figures), rows=list(rows)))
    learners = [c for c in controllers if c in _LEARNERS]
    if GAINS_SCENARIO in scenarios and learners:
        run = {"scenario": GAINS_SCENARIO, "controllers": learners, "seed": seeds[0],
               "plant": plant, "fmu_path": fmu_path, "t_end": t_end}  # fmt: skip
        figure_jobs.append(FigureJob("gains", GAINS_SCENARIO, str(figures), gains_run=run))
    return figure_jobs


def write_outputs(
    out: str | os.PathLike[str],
    *,
    configs: Sequence[Any],
    variant_configs: Sequence[Any] = (),
    variant_of: Mapping[str, str] | None = None,
    seeds: Sequence[int],
    scenarios: Sequence[str],
    t_min: Mapping[str, float] | None = None,
    event_times: Mapping[str, float] | None = None,
    plant: str = "analytical",
    fmu_path: str | None = None,
    t_end: float = 5.0,
    pairs: Sequence[tuple[Any, Sequence[Any], Mapping[str, str]]] = (),
    jobs: int = 1,
) -> dict[str, Path]:
    """Write the tables, comparisons, claims, figures and report of a campaign in ``out``.

    Each file is written atomically (:mod:`~nnpid_cosim.analysis.atomic`): complete or not
    at all. ``report.md``, the index of the others, is removed first and written last, so
    it exists only when every output of this call was written.

    Parameters
    ----------
    out : path
        The campaign folder (with ``metrics.csv`` and ``traces/``).
    configs, variant_configs : sequences of RunConfig
        The runs of the campaign and of the variants (``out/ablations``).
    variant_of : mapping
        Variant run id -> variant name.
    seeds : sequence of int
        The seeds; the figures show the first.
    scenarios : sequence of str
        The scenarios and tasks run.
    t_min : mapping, optional
        Minimum move time (s) per scenario.
    event_times : mapping, optional
        scenario -> instant of its disturbance or payload change (s), marked in the figures.
    plant, fmu_path, t_end
        Of the gains figure's extra runs (the same as the campaign's; t_end in s).
    pairs : sequence of (EvaluationPair, configs, names)
        Every tuned setting and replicate (:mod:`nnpid_cosim.experiments.settings_runs`)
        with its own runs (in ``out/settings/<label>``) and their run id -> controller
        name; each gets its comparisons (``setting``, ``replicate`` columns) and claims
        (:mod:`nnpid_cosim.experiments.report_settings`).
    jobs : int
        Worker processes for the pairs' comparisons
        (:mod:`nnpid_cosim.experiments.parallel_comparisons`) and the figures
        (:mod:`nnpid_cosim.experiments.report_figures`); 1 computes and draws them in this
        process, with the same outputs. A figure that fails is left out with a warning
        naming it; the others are written and listed.

    Returns
    -------
    dict
        name -> path of every file written.
    """
    from nnpid_cosim.experiments.report_figures import start_figures
    from nnpid_cosim.experiments.sweep import trace_path
    from nnpid_cosim.traces import read_trace

    root = Path(out)
    (root / "report.md").unlink(missing_ok=True)  # written last: complete outputs only
    event_times = dict(event_times or {})
    files: dict[str, Path] = {}
    rows = load_metrics(root / "metrics.csv")
    controllers = sorted({str(r["controller"]) for r in rows})
    seeds_text = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
    # the figures are drawn by workers while the tables and comparisons are computed
    figures_drawn = start_figures(
        _figure_jobs(root, rows, configs, scenarios, seeds, controllers, event_times, plant,
                     fmu_path, t_end), workers=jobs,
    )  # fmt: skip
    try:
        files["table1"] = root / "table1.md"
        build_table1(rows, files["table1"], t_min=t_min)
        comparisons: list[dict[str, object]] = []
        settings_text = ""
        if "nnpid-ac" in controllers and len(controllers) > 1:
            comparisons, every_pair, settings_text = pair_outputs(
                root, rows, pairs, plant, t_end, variant_metrics, jobs
            )
            files["comparisons"] = write_comparisons(every_pair, root / "comparisons.csv")

        variant_rows: list[dict[str, object]] = []
        variant_comparisons: list[dict[str, object]] = []
        if variant_configs:
            vroot = root / "ablations"
            variant_rows = variant_metrics(vroot, variant_configs, variant_of or {})
            files["ablation_metrics"] = vroot / "metrics.csv"
            if variant_rows:
                vscen = {str(r["scenario"]) for r in variant_rows}
                own = [r for r in rows if r["controller"] == "nnpid-ac" and r["scenario"] in vscen]
                names = sorted({str(r["controller"]) for r in variant_rows})
                variant_comparisons = comparison_rows(own + variant_rows, baselines=names,
                                                      plant=plant)  # fmt: skip
                files["ablation_comparisons"] = write_comparisons(
                    variant_comparisons, vroot / "comparisons.csv"
                )
                warm = warm_start_comparisons(rows, variant_rows, plant)
                if warm:
                    files["warm_start"] = write_comparisons(
                        warm, vroot / "warm_start_comparisons.csv"
                    )
        if comparisons:
            # the rule claim's own Holm family: NNPID-AC against the claim variants on the claim
            # scenarios only, the same with or without --ablations
            from nnpid_cosim.experiments.ablations import CLAIM_SCENARIOS, CLAIM_VARIANTS

            claim_rows = [
                r
                for r in variant_rows
                if r["controller"] in CLAIM_VARIANTS and r["scenario"] in CLAIM_SCENARIOS
            ]
            rule_comparisons = []
            if claim_rows:
                own = [r for r in rows if r["controller"] == "nnpid-ac"
                       and r["scenario"] in CLAIM_SCENARIOS]  # fmt: skip
                rule_comparisons = comparison_rows(
                    own + claim_rows, baselines=sorted({str(r["controller"]) for r in claim_rows}),
                    plant=plant,
                )  # fmt: skip
            claims = evaluate_claims(comparisons, rows, variant_comparisons=rule_comparisons)
            files["claims"], files["claims_json"] = write_claims(
                claims, rows, root, variant_metrics=variant_rows, seeds_text=seeds_text,
                run_length_s=task_lengths(scenarios, t_end),
                setting_text="the registered settings",
            )  # fmt: skip
            if settings_text:
                text = files["claims"].read_text()
                atomic_write_text(files["claims"], text.rstrip() + "\n\n" + settings_text)

        from nnpid_cosim.experiments.ablations import CLAIM_VARIANTS

        (root / "ablations.md").unlink(missing_ok=True)  # an earlier --ablations run's
        if any(n not in CLAIM_VARIANTS for n in (variant_of or {}).values()):
            divergence = {}
            by_cell: dict[tuple[str, str], dict[int, Any]] = {}
            for c in variant_configs:
                path = trace_path(root / "ablations", c, "run_id")
                if path.exists():
                    key = ((variant_of or {})[c.run_id], c.scenario)
                    by_cell.setdefault(key, {})[c.seed] = read_trace(path)
            for key, traces in by_cell.items():
                divergence[key] = divergence_report(traces)
            files["ablations"] = root / "ablations.md"
            atomic_write_text(
                files["ablations"],
                _ablations_markdown(variant_rows, variant_comparisons, divergence,
                                    list(rows) + list(variant_rows)),
            )  # fmt: skip
    except BaseException:  # Ctrl-C or an error: the figures not started are not drawn
        figures_drawn.cancel()
        raise
    figure_files, figure_failures = figures_drawn.collect()
    for failure in figure_failures:
        warnings.warn(f"figure not written: {failure.label}: {failure.error}", stacklevel=2)
    files["report"] = root / "report.md"
    atomic_write_text(
        files["report"],
        _report_markdown(
            root, rows, files, figure_files, seeds_text, scenarios, [p for p, _, _ in pairs]
        ),  # fmt: skip
    )
    return files


def _report_markdown(root: Path, rows: Sequence[Mapping[str, Any]], files: Mapping[str, Path],
                     figures: Sequence[Path], seeds_text: str,
                     scenarios: Sequence[str], pairs: Sequence[Any] = ()) -> str:  # fmt: skip
    def rel(p: Path) -> str:
        return os.path.relpath(p, root)

    controllers = [c for c in CONTROLLER_LABELS if any(r["controller"] == c for r in rows)]
    n_runs = len({(r["scenario"], r["controller"], r["seed"]) for r in rows})
    lines = [
        "# Reproduction report",
        "",
        f"{n_runs} runs: scenarios and tasks {', '.join(scenarios)}; controllers "
        f"{', '.join(CONTROLLER_LABELS.get(c, c) for c in controllers)}; {seeds_text} (a "
        "controller whose initial state does not depend on the seed runs once on a scenario "
        "without measurement noise: its run is the same on every seed). "
        "Settings, versions and the machine: [run.json](run.json).",
        "",
        f"- [Table 1 and every scenario]({rel(files['table1'])}): medians with bootstrap 95 % "
        "confidence intervals",
    ]
    if "claims" in files:
        lines.append(f"- [The paper's claims, decided]({rel(files['claims'])}) "
                     f"(machine-readable: [claims.json]({rel(files['claims_json'])}))")  # fmt: skip
    if "comparisons" in files:
        lines.append(
            f"- [comparisons.csv]({rel(files['comparisons'])}): NNPID-AC paired against "
            "each baseline per scenario, joint and metric (Wilcoxon signed-rank, Holm)"
        )
    if "ablations" in files:
        lines.append(f"- [Ablations]({rel(files['ablations'])})")
    if "warm_start" in files:
        lines.append(
            f"- [ablations/warm_start_comparisons.csv]({rel(files['warm_start'])}): the "
            "warm-started NNPID-AC against the warm-started CKF-NNPID and NNPID"
        )
    if "ablation_comparisons" in files:
        lines.append(f"- [ablations/comparisons.csv]({rel(files['ablation_comparisons'])}): "
                     "NNPID-AC against its variants")  # fmt: skip
    lines.append("- [metrics.csv](metrics.csv): every run, joint and metric (registered settings)")
    if pairs:
        lines.append(
            "- Per tuned setting and replicate ("
            + ", ".join(p.label for p in pairs)
            + "): verdicts in [claims.md](claims.md) and [claims_settings.json]"
            "(claims_settings.json), comparisons in comparisons.csv (columns setting, "
            "replicate), runs other than the registered ones in settings/<setting>-<replicate>/"
        )
    if any(p.legacy for p in pairs):
        lines.append(
            "- The tuning record predates the settings: read as the `projected` setting, "
            "replicate 0 (the registered settings); `paper` is not tuned in it"
        )
    if "claims" in files:
        import json

        claims = json.loads(Path(files["claims_json"]).read_text())
        lines += ["", "## Verdicts", "", "| claim | verdict |", "|---|---|"]
        lines += [f"| {c['spec']['statement']} | {c['verdict']} |" for c in claims]
    lines += ["", "## Figures", "", "Seed of the traces shown: the first seed; PNG shown, PDF "
              "beside each.", ""]  # fmt: skip
    for path in figures:
        if path.suffix == ".png":
            pdf = path.with_suffix(".pdf")
            lines += [f"![{path.stem}]({rel(path)})", "",
                      f"[{path.stem}.pdf]({rel(pdf)})", ""]  # fmt: skip
    return "\n".join(lines).rstrip() + "\n"
