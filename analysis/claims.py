"""A verdict per claim of the paper, decided from a run's data (``claims.md``, ``claims.json``).

Each claim of :data:`CLAIMS` names the test that decides it and the rows of data it rests
on; nothing here is written by hand but the claims' wording and the decision rules:

Comparison claims ("NNPID-AC is best at ...")
    The rows of ``comparisons.csv`` (:func:`nnpid_cosim.analysis.statistics.comparison_rows`:
    NNPID-AC paired with a baseline over the seeds, two-sided Wilcoxon signed-rank test,
    Holm-corrected within each scenario and metric) for the claim's scenario, joints and
    metrics, against the paper's baselines :data:`PAPER_BASELINES` (PID, NNPID, Hybrid
    CKF-NNPID). The claim is **supported** when every one of those rows is ``better``, **not
    supported** when any is ``worse`` (a baseline is significantly better there), and **not
    distinguishable** otherwise. The same rule over every registered baseline (with the
    tuned and searched PIDs) is reported beside it.
Stability claim ("only NNPID-AC keeps joint 3 stable at maximum load")
    A run keeps a joint stable when it does not diverge and the joint settles into the 2 %
    band before the end (a finite ``settling_time_s``). For each paper baseline the stable
    counts of NNPID-AC and the baseline over the seeds are compared with Fisher's exact test
    (``scipy.stats.fisher_exact``, two-sided; a seed-independent baseline's one run stands
    for every seed), Holm-corrected over the baselines. **Supported** when NNPID-AC is stable
    more often than every baseline with Holm p < 0.05; **not supported** when a baseline is
    stable at least as often as NNPID-AC, or NNPID-AC on fewer than half of the seeds; **not
    distinguishable** otherwise.
Rule claim ("the fifth-degree rule is more accurate than the third-degree rule")
    NNPID-AC (Jia's fifth-degree rule) paired by seed with the variant ``nnpid-ac-ckf3``
    (the same controller with the third-degree rule, :mod:`nnpid_cosim.experiments.ablations`): the
    same
    signed-rank test and Holm correction, decided by the comparison rule above.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from ..constants import DURATION, N_JOINTS
from .atomic import atomic_write_text
from .statistics import ALPHA, holm
from .tables import CONTROLLER_LABELS, METRIC_COLUMNS, summarize

__all__ = [
    "PAPER_BASELINES",
    "CLAIM_VERDICTS",
    "ClaimSpec",
    "ClaimResult",
    "CLAIMS",
    "aggregate_verdict",
    "stability_counts",
    "evaluate_claims",
    "claims_markdown",
    "write_claims",
]

#: The baselines of the paper's comparison.
PAPER_BASELINES: tuple[str, ...] = ("pid", "nnpid", "ckf-nnpid")

#: The possible verdicts of a claim.
CLAIM_VERDICTS: tuple[str, ...] = (
    "supported",
    "not supported",
    "equivalent",
    "not distinguishable",
    "not tested",
)

_TABLE1 = ("e_ss_deg", "peak_time_s", "settling_time_s", "overshoot_pct")


@dataclass(frozen=True)
class ClaimSpec:
    """One claim of the paper and the data that decide it.

    Attributes
    ----------
    key : str
        Short name.
    statement : str
        The claim in words.
    kind : {"comparison", "stability", "rule"}
        Which test decides it (module docstring).
    scenarios : tuple of str
        Scenarios whose rows count.
    joints : tuple of int
        Joints (1-4) whose rows count.
    metrics : tuple of str
        Metric columns whose rows count (for ``stability``: unused).
    baseline : str
        For ``rule``: the variant compared with NNPID-AC.
    """

    key: str
    statement: str
    kind: str
    scenarios: tuple[str, ...]
    joints: tuple[int, ...] = tuple(range(1, N_JOINTS + 1))
    metrics: tuple[str, ...] = ()
    baseline: str = ""


#: The paper's claims.
CLAIMS: tuple[ClaimSpec, ...] = (
    *(
        ClaimSpec(f"max-load-{m}", f"At maximum load NNPID-AC has the best {METRIC_COLUMNS[m][0]} "
                  "of joint 2 (the paper's Table 1)", "comparison", ("max-load",), (2,), (m,))
        for m in _TABLE1
    ),
    ClaimSpec("no-load", "Without load NNPID-AC performs best (every joint; e_ss, Tp, Ts, %OS "
              "and IAE)", "comparison", ("no-load",), metrics=(*_TABLE1, "iae_deg_s")),
    ClaimSpec("disturbance", "Under the torque disturbance NNPID-AC performs best (every joint; "
              "peak deviation, recovery time and IAE)", "comparison", ("disturbance",),
              metrics=("peak_deviation_deg", "recovery_time_s", "iae_deg_s")),
    ClaimSpec("joint3-stable", "Only NNPID-AC keeps joint 3 stable at maximum load", "stability",
              ("max-load",), (3,)),
    ClaimSpec("rule", "The fifth-degree cubature rule is more accurate than the third-degree "
              "rule (NNPID-AC with Jia's rule against the same with the third-degree rule; "
              "no-load and maximum load, every joint; e_ss, Ts, %OS and IAE)", "rule",
              ("no-load", "max-load"),
              metrics=("e_ss_deg", "settling_time_s", "overshoot_pct", "iae_deg_s"),
              baseline="nnpid-ac-ckf3"),
)  # fmt: skip


@dataclass
class ClaimResult:
    """The verdict of one claim and the rows it rests on.

    Attributes
    ----------
    spec : ClaimSpec
        The claim.
    verdict : str
        Against the paper's baselines (or the variant): one of :data:`CLAIM_VERDICTS`.
    verdict_all : str
        The same rule against every registered baseline ("" where it does not apply).
    rows : list of dict
        The deciding rows (comparisons rows, or stability rows).
    counts : dict
        Verdict -> number of rows, against the paper's baselines.
    counts_all : dict
        The same over every baseline.
    """

    spec: ClaimSpec
    verdict: str
    verdict_all: str = ""
    rows: list[dict[str, Any]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    counts_all: dict[str, int] = field(default_factory=dict)


def aggregate_verdict(verdicts: Sequence[str]) -> str:
    """A claim's verdict from its rows' verdicts (better / worse / equivalent /
    indistinguishable).

    ``supported`` when every row is ``better``, ``not supported`` when any is ``worse``,
    ``equivalent`` when every row is ``equivalent`` (shown equal within the margins: NNPID-AC
    is not better, nor worse), ``not distinguishable`` otherwise, ``not tested`` without rows.
    """
    verdicts = list(verdicts)
    if not verdicts:
        return "not tested"
    if any(v == "worse" for v in verdicts):
        return "not supported"
    if all(v == "better" for v in verdicts):
        return "supported"
    if all(v == "equivalent" for v in verdicts):
        return "equivalent"
    return "not distinguishable"


def _count(rows: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    out = {"better": 0, "worse": 0, "equivalent": 0, "indistinguishable": 0}
    for r in rows:
        out[str(r["verdict"])] = out.get(str(r["verdict"]), 0) + 1
    return out


def _select(comparisons: Sequence[Mapping[str, Any]], spec: ClaimSpec) -> list[dict[str, Any]]:
    return [
        dict(r)
        for r in comparisons
        if r["scenario"] in spec.scenarios
        and int(r["joint"]) in spec.joints
        and r["metric"] in spec.metrics
    ]


def _stable(row: Mapping[str, Any]) -> bool:
    value = float(row["settling_time_s"])
    return not bool(row["diverged"]) and math.isfinite(value)


def stability_counts(
    metrics: Sequence[Mapping[str, Any]], *, scenario: str, joint: int, n_seeds: int
) -> dict[str, tuple[int, int]]:
    """controller -> (stable runs, runs) of one joint in one scenario.

    A controller with one run (seed-independent) stands for ``n_seeds`` identical runs.
    """
    out: dict[str, tuple[int, int]] = {}
    by_ctrl: dict[str, list[bool]] = {}
    for row in metrics:
        if row["scenario"] == scenario and int(row["joint"]) == joint:
            by_ctrl.setdefault(str(row["controller"]), []).append(_stable(row))
    for ctrl, flags in by_ctrl.items():
        if len(flags) == 1 and n_seeds > 1:
            flags = flags * n_seeds
        out[ctrl] = (int(sum(flags)), len(flags))
    return out


def _stability(
    spec: ClaimSpec, metrics: Sequence[Mapping[str, Any]], baselines: Sequence[str]
) -> ClaimResult:
    scenario, joint = spec.scenarios[0], spec.joints[0]
    n_seeds = len({int(r["seed"]) for r in metrics if r["controller"] == "nnpid-ac"})
    counts = stability_counts(metrics, scenario=scenario, joint=joint, n_seeds=n_seeds)
    if "nnpid-ac" not in counts:
        return ClaimResult(spec, "not tested")
    k, n = counts["nnpid-ac"]
    rows = []
    for base in [b for b in baselines if b in counts]:
        kb, nb = counts[base]
        p = float(stats.fisher_exact([[k, n - k], [kb, nb - kb]]).pvalue)
        rows.append({"baseline": base, "stable": kb, "runs": nb, "p_value": min(p, 1.0)})
    adjusted = holm([r["p_value"] for r in rows]) if rows else []
    for r, p_adj in zip(rows, adjusted, strict=True):
        r["p_holm"] = float(p_adj)
        more = k / n > r["stable"] / r["runs"]
        r["verdict"] = "better" if (more and p_adj < ALPHA) else (
            "worse" if r["stable"] / r["runs"] >= k / n else "indistinguishable"
        )  # fmt: skip

    def decide(subset: list[dict[str, Any]]) -> str:
        if not subset:
            return "not tested"
        if k < n / 2 or any(r["verdict"] == "worse" for r in subset):
            return "not supported"
        return "supported" if all(r["verdict"] == "better" for r in subset) else (
            "not distinguishable"
        )  # fmt: skip

    paper = [r for r in rows if r["baseline"] in PAPER_BASELINES]
    result = ClaimResult(spec, decide(paper), decide(rows), rows, _count(paper), _count(rows))
    result.rows.insert(0, {"baseline": "nnpid-ac", "stable": k, "runs": n})
    return result


def evaluate_claims(
    comparisons: Sequence[Mapping[str, Any]],
    metrics: Sequence[Mapping[str, Any]],
    *,
    variant_comparisons: Sequence[Mapping[str, Any]] = (),
    claims: Sequence[ClaimSpec] = CLAIMS,
) -> list[ClaimResult]:
    """The verdict of every claim from a run's data.

    Parameters
    ----------
    comparisons : sequence of mappings
        Rows of ``comparisons.csv`` (NNPID-AC against the baselines).
    metrics : sequence of mappings
        Rows of ``metrics.csv`` (``analysis.tables.load_metrics``), for the stability claim.
    variant_comparisons : sequence of mappings
        Rows comparing NNPID-AC with its variants (``ablations/comparisons.csv``).
    claims : sequence of ClaimSpec
        The claims (default :data:`CLAIMS`).
    """
    baselines = sorted({str(r["baseline"]) for r in comparisons} | set(PAPER_BASELINES))
    baselines = [b for b in baselines if b != "nnpid-ac"]
    out = []
    for spec in claims:
        if spec.kind == "stability":
            out.append(_stability(spec, metrics, baselines))
            continue
        if spec.kind == "rule":
            rows = [r for r in _select(variant_comparisons, spec) if r["baseline"] == spec.baseline]
            out.append(ClaimResult(spec, aggregate_verdict([r["verdict"] for r in rows]), "",
                                   rows, _count(rows), {}))  # fmt: skip
            continue
        rows = _select(comparisons, spec)
        paper = [r for r in rows if r["baseline"] in PAPER_BASELINES]
        out.append(
            ClaimResult(
                spec,
                aggregate_verdict([r["verdict"] for r in paper]),
                aggregate_verdict([r["verdict"] for r in rows]),
                rows,
                _count(paper),
                _count(rows),
            )
        )
    return out


def _num(value: float, spec: str = "{:.3g}") -> str:
    if isinstance(value, float) and math.isinf(value):
        return "n.s." if value > 0 else "-inf"
    if isinstance(value, float) and math.isnan(value):
        return "-"
    return spec.format(value)


def _label(name: str) -> str:
    return CONTROLLER_LABELS.get(name, name)


def _median_text(metrics: Sequence[Mapping[str, Any]], ctrl: str, scenario: str, joint: int,
                 metric: str) -> str:  # fmt: skip
    s = summarize(metrics, metric, scenario=scenario, controller=ctrl, joint=joint)
    if s.n == 0:
        return "-"
    spec = METRIC_COLUMNS[metric][1]
    text = _num(s.median, spec)
    if s.n > 1:
        text += f" [{_num(s.ci_low, spec)}, {_num(s.ci_high, spec)}]"
    return text


def claims_markdown(
    results: Sequence[ClaimResult],
    metrics: Sequence[Mapping[str, Any]],
    *,
    variant_metrics: Sequence[Mapping[str, Any]] = (),
    seeds_text: str = "",
    run_length_s: Mapping[str, float] | None = None,
    setting_text: str = "",
) -> str:
    """``claims.md``: each claim, its test, its numbers and its verdict.

    Parameters
    ----------
    results : sequence of ClaimResult
        From :func:`evaluate_claims`.
    metrics, variant_metrics : sequence of mappings
        Rows of ``metrics.csv`` and of ``ablations/metrics.csv`` (for the medians shown).
    seeds_text : str
        How the seeds are described (e.g. "seeds 100-119").
    run_length_s : mapping, optional
        scenario -> run length (s), for the never-excited joints
        (:func:`~nnpid_cosim.analysis.learning_report.diagnostic_lines`; default 5 s each).
    setting_text : str
        The tuned setting and replicate the rows come from (stated in the text).
    """
    from .learning_report import diagnostic_lines

    lines = [
        "# The paper's claims, decided from this run",
        "",
        f"Generated by `nnpid-cosim reproduce` from this run's metrics ({seeds_text}). Medians "
        "with bootstrap 95 % confidence intervals; diff = NNPID-AC - baseline (median of the "
        "paired differences, lower is better for every metric); p = two-sided Wilcoxon "
        "signed-rank test, p_holm = Holm-corrected within each scenario and metric over every "
        "joint and baseline; n.s. = not settled (counted as worse than any number). "
        "`equivalent` = the median difference lies inside the stated margin (TOST, Holm: "
        "0.02 s on the times, 1 % on %OS, 0.05 deg on e_ss, 10 % of the baseline's median "
        "otherwise).",
        "",
        "Decision rule of a comparison claim: **supported** when NNPID-AC is significantly "
        "better (p_holm < 0.05) in every row against the paper's baselines (PID, NNPID, "
        "Hybrid CKF-NNPID), **not supported** when a baseline is significantly better in any "
        "row, **equivalent** when every row is shown equal within its margin, **not "
        "distinguishable** otherwise. The same rule over every registered baseline "
        "is given beside it.",
        "",
        "| claim | verdict (paper's baselines) | verdict (every baseline) |",
        "|---|---|---|",
    ]
    for r in results:
        lines.append(f"| {r.spec.statement} | **{r.verdict}** | {r.verdict_all or '-'} |")
    lines.append("")
    for r in results:
        lines += [f"## {r.spec.statement}", "", f"Verdict: **{r.verdict}**."]
        if r.spec.kind == "stability":
            lines += _stability_lines(r)
        else:
            lines += _comparison_lines(r, metrics, variant_metrics)
        lines.append("")
    lengths = dict(run_length_s or {})
    for name in {str(m["scenario"]) for m in metrics} - set(lengths):
        lengths[name] = DURATION  # the default run length (s)
    lines += diagnostic_lines(metrics, lengths, setting_text=setting_text)
    return "\n".join(lines).rstrip() + "\n"


def _stability_lines(r: ClaimResult) -> list[str]:
    if not r.rows:
        return ["", "No NNPID-AC runs in this scenario."]
    own = r.rows[0]
    lines = [
        "",
        f"Test: stable runs of joint {r.spec.joints[0]} in `{r.spec.scenarios[0]}` (not diverged "
        "and settled into the 2 % band before the end), NNPID-AC against each baseline, "
        "Fisher's exact test, Holm over the baselines. NNPID-AC: "
        f"{own['stable']}/{own['runs']} stable.",
        "",
        "| baseline | stable runs | p | p_holm | NNPID-AC stable more often |",
        "|---|---:|---:|---:|---|",
    ]
    said = {"better": "yes", "worse": "no: the baseline as often or more",
            "indistinguishable": "not significantly"}  # fmt: skip
    for row in r.rows[1:]:
        lines.append(
            f"| {_label(row['baseline'])} | {row['stable']}/{row['runs']} | "
            f"{_num(row['p_value'])} | {_num(row['p_holm'])} | {said[row['verdict']]} |"
        )
    return lines


def _comparison_lines(
    r: ClaimResult,
    metrics: Sequence[Mapping[str, Any]],
    variant_metrics: Sequence[Mapping[str, Any]],
) -> list[str]:
    if not r.rows:
        return ["", "No data for this claim in this run (scenario, controller or variant "
                "not run)."]  # fmt: skip
    pool = list(metrics) + list(variant_metrics)
    shown = [x for x in r.rows if r.spec.kind == "rule" or x["baseline"] in PAPER_BASELINES]
    c = r.counts
    lines = [
        "",
        f"Rows against {'the variant' if r.spec.kind == 'rule' else 'the paper baselines'}: "
        f"{c.get('better', 0)} better, {c.get('worse', 0)} worse, "
        f"{c.get('equivalent', 0)} equivalent, "
        f"{c.get('indistinguishable', 0)} indistinguishable.",
    ]
    if r.counts_all and r.spec.kind != "rule":
        a = r.counts_all
        lines.append(
            f"Against every registered baseline: {a.get('better', 0)} better, "
            f"{a.get('worse', 0)} worse, {a.get('equivalent', 0)} equivalent, "
            f"{a.get('indistinguishable', 0)} indistinguishable "
            f"(verdict: {r.verdict_all})."
        )
    lines += [
        "",
        "| scenario | joint | metric | baseline | NNPID-AC | baseline's | diff [95 % CI] | p | "
        "p_holm | NNPID-AC is |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for x in shown:
        s, j, m, b = x["scenario"], int(x["joint"]), x["metric"], x["baseline"]
        lines.append(
            f"| {s} | {j} | {METRIC_COLUMNS[m][0]} | {_label(b)} | "
            f"{_median_text(pool, 'nnpid-ac', s, j, m)} | {_median_text(pool, b, s, j, m)} | "
            f"{_num(float(x['median_diff']))} [{_num(float(x['ci_low']))}, "
            f"{_num(float(x['ci_high']))}] | {_num(float(x['p_value']))} | "
            f"{_num(float(x['p_holm']))} | {x['verdict']} |"
        )
    return lines


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def write_claims(
    results: Sequence[ClaimResult],
    metrics: Sequence[Mapping[str, Any]],
    out_dir: str | os.PathLike[str],
    *,
    variant_metrics: Sequence[Mapping[str, Any]] = (),
    seeds_text: str = "",
    run_length_s: Mapping[str, float] | None = None,
    setting_text: str = "",
) -> tuple[Path, Path]:
    """Write ``claims.md`` and ``claims.json`` (the verdicts and rows) into ``out_dir``, each
    atomically."""
    out = Path(out_dir)
    md = out / "claims.md"
    atomic_write_text(
        md,
        claims_markdown(
            results,
            metrics,
            variant_metrics=variant_metrics,
            seeds_text=seeds_text,
            run_length_s=run_length_s,
            setting_text=setting_text,
        ),
    )
    js = out / "claims.json"
    atomic_write_text(js, json.dumps(_jsonable([asdict(r) for r in results]), indent=1))
    return md, js
