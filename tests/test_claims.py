"""Tests of nnpid_cosim.analysis.claims: each verdict follows the data (flip the data, flip
the verdict), on synthetic metrics rows over the 20 evaluation seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.analysis.claims import (
    CLAIMS,
    PAPER_BASELINES,
    aggregate_verdict,
    evaluate_claims,
    stability_counts,
)
from nnpid_cosim.analysis.claims_report import claims_markdown
from nnpid_cosim.analysis.statistics import comparison_rows
from nnpid_cosim.analysis.tables import METRIC_COLUMNS
from nnpid_cosim.constants import EVALUATION_SEEDS

SEEDS = EVALUATION_SEEDS
LEARNERS = ("nnpid-ac", "nnpid", "ckf-nnpid")


def _rows(level: dict[str, float], *, scenarios=("no-load", "max-load", "disturbance"),
          controllers=(*LEARNERS, "pid"), unstable=()) -> list[dict[str, object]]:  # fmt: skip
    """Every metric = 10 level[controller] (1 + noise); the PID runs once (seed-independent);
    ``unstable`` (controller, scenario, joint) never settles."""
    rng = np.random.default_rng(3)
    rows = []
    for scenario in scenarios:
        for ctrl in controllers:
            for seed in SEEDS[:1] if ctrl == "pid" else SEEDS:
                for joint in (1, 2, 3, 4):
                    row: dict[str, object] = dict(scenario=scenario, controller=ctrl,
                                                  plant="analytical", joint=joint, seed=seed,
                                                  diverged=False)  # fmt: skip
                    for m in METRIC_COLUMNS:  # x 10: differences well beyond the margins
                        noise = 0.05 * rng.standard_normal()
                        # the seed-independent PID: its one run at its level exactly
                        row[m] = 10.0 * level[ctrl] * (1.0 + (0.0 if ctrl == "pid" else noise))
                    if (ctrl, scenario, joint) in unstable:
                        row["settling_time_s"] = math.nan
                    rows.append(row)
    return rows


def _verdicts(rows, variant_rows=()):
    comparisons = comparison_rows(rows, n_resamples=200)
    variant_comparisons = []
    if variant_rows:
        own = [r for r in rows if r["controller"] == "nnpid-ac"]
        variant_comparisons = comparison_rows(
            own + list(variant_rows), baselines=["nnpid-ac-ckf3"], n_resamples=200
        )
    results = evaluate_claims(comparisons, rows, variant_comparisons=variant_comparisons)
    return {r.spec.key: r for r in results}


def test_aggregate_rule() -> None:
    assert aggregate_verdict(["better"] * 3) == "supported"
    assert aggregate_verdict(["better", "worse", "better"]) == "not supported"
    assert aggregate_verdict(["better", "indistinguishable"]) == "not distinguishable"
    assert aggregate_verdict(["equivalent", "equivalent"]) == "equivalent"
    assert aggregate_verdict(["equivalent", "better"]) == "not distinguishable"
    assert aggregate_verdict(["equivalent", "worse"]) == "not supported"
    assert aggregate_verdict([]) == "not tested"


def test_a_clearly_better_nnpid_ac_supports_the_claims_and_a_worse_one_does_not() -> None:
    good = _verdicts(_rows({"nnpid-ac": 1.0, "nnpid": 2.0, "ckf-nnpid": 2.0, "pid": 3.0}))
    for key in ("max-load-e_ss_deg", "max-load-settling_time_s", "no-load", "disturbance"):
        assert good[key].verdict == "supported", key
        paper_rows = [r for r in good[key].rows if r["baseline"] in PAPER_BASELINES]
        assert paper_rows and good[key].counts["better"] == len(paper_rows)
    bad = _verdicts(_rows({"nnpid-ac": 3.0, "nnpid": 2.0, "ckf-nnpid": 2.0, "pid": 1.0}))
    for key in ("max-load-e_ss_deg", "max-load-overshoot_pct", "no-load", "disturbance"):
        assert bad[key].verdict == "not supported", key
    same = _verdicts(_rows({"nnpid-ac": 1.0, "nnpid": 1.0, "ckf-nnpid": 1.0, "pid": 1.0}))
    assert same["max-load-peak_time_s"].verdict == "not distinguishable"


def test_one_better_baseline_is_enough_to_reject_best() -> None:
    v = _verdicts(_rows({"nnpid-ac": 1.0, "nnpid": 2.0, "ckf-nnpid": 0.5, "pid": 3.0}))
    result = v["max-load-e_ss_deg"]
    assert result.verdict == "not supported"
    assert {r["baseline"] for r in result.rows if r["verdict"] == "worse"} == {"ckf-nnpid"}


def test_stability_claim_follows_which_controllers_settle_joint_3() -> None:
    level = {"nnpid-ac": 1.0, "nnpid": 1.0, "ckf-nnpid": 1.0, "pid": 1.0}
    only = [(c, "max-load", 3) for c in ("nnpid", "ckf-nnpid", "pid")]
    v = _verdicts(_rows(level, unstable=only))
    assert v["joint3-stable"].verdict == "supported"
    counts = stability_counts(_rows(level, unstable=only), scenario="max-load", joint=3,
                              n_seeds=len(SEEDS))  # fmt: skip
    assert counts["nnpid-ac"] == (20, 20) and counts["pid"] == (0, 20)  # one run stands for 20
    # a baseline that also settles: the claim of "only NNPID-AC" fails
    v = _verdicts(_rows(level, unstable=only[1:]))
    assert v["joint3-stable"].verdict == "not supported"
    # NNPID-AC itself unstable: not supported either
    v = _verdicts(_rows(level, unstable=[("nnpid-ac", "max-load", 3)]))
    assert v["joint3-stable"].verdict == "not supported"


def test_rule_claim_compares_with_the_third_degree_variant() -> None:
    rows = _rows({"nnpid-ac": 1.0, "nnpid": 1.0, "ckf-nnpid": 1.0, "pid": 1.0},
                 scenarios=("no-load", "max-load"))  # fmt: skip
    worse_rule = [
        dict(r, controller="nnpid-ac-ckf3", **{m: 2.0 * float(r[m]) for m in METRIC_COLUMNS})
        for r in rows
        if r["controller"] == "nnpid-ac"
    ]
    assert _verdicts(rows, worse_rule)["rule"].verdict == "supported"
    better_rule = [dict(r, **{m: 0.5 * float(r[m]) for m in METRIC_COLUMNS}) for r in worse_rule]
    better_rule = [dict(r, **{m: 0.25 * float(r[m]) for m in METRIC_COLUMNS}) for r in better_rule]
    assert _verdicts(rows, better_rule)["rule"].verdict == "not supported"
    assert _verdicts(rows)["rule"].verdict == "not tested"  # without the variant's runs


def test_markdown_states_each_claim_its_verdict_and_numbers() -> None:
    rows = _rows({"nnpid-ac": 1.0, "nnpid": 2.0, "ckf-nnpid": 2.0, "pid": 3.0})
    results = evaluate_claims(comparison_rows(rows, n_resamples=200), rows)
    text = claims_markdown(results, rows, seeds_text="seeds 100-119")
    for spec, r in zip(CLAIMS, results, strict=True):
        assert f"## {spec.statement}" in text
        assert f"| {spec.statement} | **{r.verdict}** |" in text
    assert "NNPID-AC stable more often" in text and "20/20" in text


@pytest.mark.parametrize("metric", ["e_ss_deg", "overshoot_pct"])
def test_flipping_one_metric_flips_only_its_claim(metric: str) -> None:
    level = {"nnpid-ac": 1.0, "nnpid": 2.0, "ckf-nnpid": 2.0, "pid": 3.0}
    rows = _rows(level)
    for r in rows:
        if r["controller"] == "nnpid-ac" and r["scenario"] == "max-load" and r["joint"] == 2:
            r[metric] = 10.0 * float(r[metric])
    v = _verdicts(rows)
    assert v[f"max-load-{metric}"].verdict == "not supported"
    other = "settling_time_s"
    assert v[f"max-load-{other}"].verdict == "supported"


def _joint3_max_load(rows, controller: str):
    return [r for r in rows if r["controller"] == controller and r["scenario"] == "max-load"
            and r["joint"] == 3]  # fmt: skip


def test_the_stability_test_is_fishers_two_sided_not_one_sided() -> None:
    level = {"nnpid-ac": 1.0, "nnpid": 1.0, "ckf-nnpid": 1.0, "pid": 1.0}
    rows = _rows(level, unstable=[("ckf-nnpid", "max-load", 3), ("pid", "max-load", 3)])
    for r in _joint3_max_load(rows, "nnpid")[:5]:  # NNPID stable on 15 of the 20 seeds
        r["settling_time_s"] = math.nan
    result = _verdicts(rows)["joint3-stable"]
    nnpid = next(r for r in result.rows if r["baseline"] == "nnpid")
    assert (nnpid["stable"], nnpid["runs"]) == (15, 20)
    # 20/20 against 15/20: the margins are 35 stable and 5 not, the hypergeometric
    # P(20 of NNPID-AC's runs stable) = C(20, 20) C(20, 15) / C(40, 35); the only table as
    # extreme on the other side (15/20 against 20/20) has the same probability, so the
    # two-sided p is twice the one-sided one
    one_sided = math.comb(20, 15) / math.comb(40, 35)
    assert nnpid["p_value"] == pytest.approx(2.0 * one_sided, rel=1e-12)
    assert nnpid["p_value"] > 0.04 > one_sided


def test_a_diverged_run_is_not_stable_even_with_a_finite_settling_time() -> None:
    level = {"nnpid-ac": 1.0, "nnpid": 1.0, "ckf-nnpid": 1.0, "pid": 1.0}
    unstable = [(c, "max-load", 3) for c in ("nnpid", "ckf-nnpid", "pid")]
    rows = _rows(level, unstable=unstable)
    for r in _joint3_max_load(rows, "nnpid-ac")[:12]:
        r["diverged"] = True  # the learner diverged; its settling time stays finite
        assert math.isfinite(float(r["settling_time_s"]))
    counts = stability_counts(rows, scenario="max-load", joint=3, n_seeds=len(SEEDS))
    assert counts["nnpid-ac"] == (8, 20)
    # stable on fewer than half of the seeds: the claim is not supported
    assert _verdicts(rows)["joint3-stable"].verdict == "not supported"
