"""Tests of the equivalence tests (TOST), the margins and the effect size, against scipy and
hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from nnpid_cosim.analysis.equivalence import (
    ABSOLUTE_MARGINS,
    effect_size,
    equivalence_margin,
    tost_p,
)
from nnpid_cosim.analysis.statistics import COMPARISON_COLUMNS, comparison_rows, holm, verdict
from nnpid_cosim.constants import EVALUATION_SEEDS


def test_the_stated_margins() -> None:
    assert equivalence_margin("peak_time_s", 0.5) == 0.02
    assert equivalence_margin("settling_time_s", 3.0) == 0.02
    assert equivalence_margin("overshoot_pct", 12.0) == 1.0
    assert equivalence_margin("e_ss_deg", 0.3) == 0.05
    # IAE and the tracking metrics: 10 % of the baseline's median
    assert equivalence_margin("iae_deg_s", 40.0) == pytest.approx(4.0)
    assert equivalence_margin("rms_error_deg", 2.5) == pytest.approx(0.25)
    # no relative margin without a finite nonzero baseline value
    assert math.isnan(equivalence_margin("iae_deg_s", 0.0))
    assert math.isnan(equivalence_margin("iae_deg_s", math.inf))
    assert set(ABSOLUTE_MARGINS) >= {"peak_time_s", "settling_time_s", "overshoot_pct", "e_ss_deg"}


def test_tost_is_the_larger_of_two_one_sided_signed_rank_tests() -> None:
    rng = np.random.default_rng(3)
    for shift in (-0.03, -0.01, 0.0, 0.004, 0.015, 0.05):
        d = shift + 0.01 * rng.standard_normal(20)
        m = 0.02
        p1 = stats.wilcoxon(d + m, alternative="greater").pvalue
        p2 = stats.wilcoxon(d - m, alternative="less").pvalue
        assert tost_p(d, m) == pytest.approx(max(p1, p2), rel=1e-12)


def test_tost_on_hand_computed_cases() -> None:
    # every difference strictly inside the margin: both one-sided exact p = 2^-20
    d = np.linspace(-0.01, 0.01, 20)
    assert tost_p(d, 0.02) == pytest.approx(2.0**-20, rel=1e-9)
    # every difference above the margin: the upper test cannot reject
    assert tost_p(d + 0.05, 0.02) > 0.5
    # a never-settling run (+inf) on every seed is outside every margin
    assert tost_p(np.full(20, math.inf), 0.02) > 0.99
    # no margin defined: equivalence not shown
    assert tost_p(d, math.nan) == 1.0


def test_tost_refuses_nan_and_bad_margins() -> None:
    with pytest.raises(ValueError, match="NaN"):
        tost_p([0.0, math.nan], 0.02)
    with pytest.raises(ValueError, match="margin must be a positive"):
        tost_p([0.0, 0.1], -1.0)
    with pytest.raises(ValueError, match="non-empty 1-D"):
        tost_p([], 0.02)


def test_effect_size() -> None:
    assert effect_size(-0.5, 5.0) == pytest.approx(-0.1)
    assert math.isnan(effect_size(0.1, 0.0))
    assert math.isnan(effect_size(math.inf, 2.0))
    assert math.isnan(effect_size(0.1, math.nan))


def test_equivalent_outranks_a_significant_difference_smaller_than_the_margin() -> None:
    assert verdict(1, 0.001, lower_is_better=True, tost_p_holm=0.01) == "equivalent"
    assert verdict(1, 0.001, lower_is_better=True, tost_p_holm=0.2) == "worse"
    assert verdict(0, 0.9, lower_is_better=True) == "indistinguishable"


def _rows(shift: float, *, spread: float = 0.002) -> list[dict]:
    rng = np.random.default_rng(11)
    out = []
    for s in EVALUATION_SEEDS:
        base = 0.5 + 0.05 * rng.standard_normal()
        noise = spread * rng.standard_normal()
        out.append(dict(scenario="no-load", controller="ckf-nnpid", joint=1, seed=s,
                        peak_time_s=base, iae_deg_s=10.0 * base))  # fmt: skip
        out.append(dict(scenario="no-load", controller="nnpid-ac", joint=1, seed=s,
                        peak_time_s=base + shift + noise,
                        iae_deg_s=10.0 * (base + shift + noise)))  # fmt: skip
    return out


def test_comparison_rows_say_equal_within_the_margin_and_worse_beyond_it() -> None:
    # 5 ms later peak time on every seed: a consistent difference, inside the 20 ms margin
    rows = comparison_rows(_rows(0.005), setting="projected", replicate=0)
    assert all(tuple(r) == COMPARISON_COLUMNS for r in rows)
    by = {r["metric"]: r for r in rows}
    assert by["peak_time_s"]["p_value"] < 1e-4  # significant ...
    assert by["peak_time_s"]["verdict"] == "equivalent"  # ... and smaller than the margin
    assert by["peak_time_s"]["setting"] == "projected" and by["peak_time_s"]["replicate"] == 0
    # IAE 0.05 deg s more on about 5 deg s: 1 %, inside the 10 % margin
    assert by["iae_deg_s"]["verdict"] == "equivalent"
    np.testing.assert_allclose([r["tost_p"] for r in rows][0], by["peak_time_s"]["tost_p"])
    # 40 ms later: outside the margin, worse
    late = {r["metric"]: r for r in comparison_rows(_rows(0.04))}
    assert late["peak_time_s"]["verdict"] == "worse"
    assert late["peak_time_s"]["tost_p"] > 0.5
    # effect size: the median difference over the baseline's median
    base = np.median([r["peak_time_s"] for r in _rows(0.04) if r["controller"] == "ckf-nnpid"])
    e = late["peak_time_s"]
    assert e["effect_size"] == pytest.approx(e["median_diff"] / base, rel=1e-12)


def test_the_verdict_uses_holm_corrected_tost_p_values() -> None:
    rows = comparison_rows(_rows(0.012, spread=0.01))
    adjusted = holm([r["tost_p"] for r in rows])  # one family per scenario and metric: 1 row
    for r, p_adj in zip(rows, adjusted, strict=True):
        assert (r["verdict"] == "equivalent") == (p_adj < 0.05)
