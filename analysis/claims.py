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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from scipy import stats

from ..constants import N_JOINTS
from .statistics import ALPHA, holm
from .tables import METRIC_COLUMNS

__all__ = [
    "PAPER_BASELINES",
    "CLAIM_VERDICTS",
    "ClaimSpec",
    "ClaimResult",
    "CLAIMS",
    "aggregate_verdict",
    "stability_counts",
    "evaluate_claims",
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
