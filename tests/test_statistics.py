"""Tests of nnpid_cosim.analysis.statistics with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from nnpid_cosim.analysis.registry import DIAGNOSTIC_COLUMNS
from nnpid_cosim.analysis.statistics import (
    COMPARISON_COLUMNS,
    LOWER_IS_BETTER,
    bootstrap_median_ci,
    compare,
    comparison_rows,
    holm,
    signed_rank_p,
    verdict,
)
from nnpid_cosim.analysis.tables import METRIC_COLUMNS
from nnpid_cosim.constants import EVALUATION_SEEDS

# --- Holm -------------------------------------------------------------------------------------


def test_holm_on_a_hand_computed_example() -> None:
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> max 0.06
    p = [0.01, 0.04, 0.03, 0.005]
    np.testing.assert_allclose(holm(p), [0.03, 0.06, 0.06, 0.02], rtol=1e-12)
    # capped at 1, and the step-down keeps the order: 0.3 x 3 = 0.9, 0.5 x 2 = 1.0, 0.9 -> 1
    np.testing.assert_allclose(holm([0.5, 0.3, 0.9]), [1.0, 0.9, 1.0], rtol=1e-12)
    assert holm([0.02]).tolist() == [0.02]  # one test: no correction
    assert holm([]).size == 0


def test_holm_lies_between_benjamini_hochberg_and_bonferroni() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        m = int(rng.integers(1, 30))
        p = rng.uniform(0.0, 0.2, m) ** 2
        adjusted = holm(p)
        # FWER control (Holm) is stricter than FDR control (BH), looser than Bonferroni
        assert np.all(adjusted >= stats.false_discovery_control(p, method="bh") - 1e-15)
        assert np.all(adjusted <= np.minimum(1.0, m * p) + 1e-15)
        assert np.all(adjusted >= p)
        # monotone in the unadjusted p-values
        order = np.argsort(p)
        assert np.all(np.diff(adjusted[order]) >= 0.0)


def test_holm_refuses_what_is_not_a_p_value() -> None:
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        holm([0.1, 1.2])
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        holm([0.1, math.nan])
    with pytest.raises(ValueError, match="1-D"):
        holm([[0.1]])


# --- bootstrap ------------------------------------------------------------------------------------


def test_bootstrap_interval_covers_the_true_median_about_95_percent_of_the_time() -> None:
    # exponential samples of size 20: the true median is ln 2; 400 repetitions, fixed seeds
    rng = np.random.default_rng(2024)
    n_reps, covered = 400, 0
    for i in range(n_reps):
        x = rng.exponential(1.0, 20)
        ci = bootstrap_median_ci(x, n_resamples=2000, seed=i)
        covered += ci.low <= math.log(2.0) <= ci.high
    # binomial(400, 0.95) has sd 1.1 %; the percentile interval of a median from 20 values is
    # slightly conservative in theory, so accept 91-99 %
    assert 0.91 <= covered / n_reps <= 0.99


def test_bootstrap_interval_matches_the_exact_bootstrap_distribution() -> None:
    # for n odd the bootstrap median is an order statistic x_(j) of the sample, with
    # P(median* <= x_(j)) = P(Binomial(n, j / n) >= (n + 1) / 2). For n = 17 that is 0.0082
    # at j = 4 and 0.0356 at j = 5, 0.9644 at j = 12 and 0.9918 at j = 13: the 2.5 % and
    # 97.5 % points are x_(5) and x_(13), 0.0106 (7 Monte Carlo sd at B = 10,000) from a jump
    n = 17
    cdf = [stats.binom.sf((n + 1) // 2 - 1, n, j / n) for j in (4, 5, 12, 13)]
    np.testing.assert_allclose(cdf, [0.0082, 0.0356, 0.9644, 0.9918], atol=1e-4)
    x = np.exp(np.linspace(0.0, 2.0, n))[::-1]  # distinct values, given unsorted
    ordered = np.sort(x)
    for seed in (0, 1, 2):
        ci = bootstrap_median_ci(x, seed=seed)
        assert (ci.low, ci.median, ci.high) == (ordered[4], ordered[8], ordered[12])


def test_bootstrap_interval_is_seeded_and_brackets_the_median() -> None:
    x = np.arange(20.0) ** 1.5
    a = bootstrap_median_ci(x, seed=3)
    assert a == bootstrap_median_ci(x, seed=3)
    assert a.median == pytest.approx(np.median(x), rel=1e-15)
    assert a.low <= a.median <= a.high
    assert a.n == 20 and a.n_resamples == 10_000 and a.confidence == 0.95
    # an interval of a bootstrap median is made of values the median can take: midpoints of
    # two order statistics of the sample
    mids = {0.5 * (u + v) for u in x for v in x} | set(x.tolist())
    assert min(abs(a.low - m) for m in mids) < 1e-9
    assert bootstrap_median_ci(np.full(7, 2.5)).low == 2.5  # a constant sample
    # +inf (a missing value) is allowed and sorts above every number
    with_inf = bootstrap_median_ci([1.0, 2.0, math.inf, math.inf, math.inf], seed=0)
    assert with_inf.median == math.inf and with_inf.low <= 2.0


def test_bootstrap_refuses_nan_and_bad_settings() -> None:
    with pytest.raises(ValueError, match="NaN at index 1"):
        bootstrap_median_ci([1.0, math.nan])
    with pytest.raises(ValueError, match="n_resamples"):
        bootstrap_median_ci([1.0, 2.0], n_resamples=10)
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_median_ci([1.0, 2.0], confidence=95)
    with pytest.raises(ValueError, match="non-empty 1-D"):
        bootstrap_median_ci([])


# --- signed-rank comparisons ------------------------------------------------------------------


def test_signed_rank_p_matches_the_exact_distribution() -> None:
    # all 5 differences positive: the exact two-sided p is 2 / 2^5
    assert signed_rank_p([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(2.0 / 32.0, rel=1e-12)
    # ranks 1..5 with rank 2 negative: W- = 2; P(W <= 2) = 3/32 (sets {}, {1}, {2}), x 2
    assert signed_rank_p([1.0, -2.0, 3.0, 4.0, 5.0]) == pytest.approx(6.0 / 32.0, rel=1e-12)
    assert signed_rank_p(np.zeros(20)) == 1.0
    # an infinite difference ranks as the largest
    assert signed_rank_p([1.0, -2.0, 3.0, 4.0, math.inf]) == pytest.approx(6 / 32, rel=1e-12)


def test_signed_rank_p_drops_tied_pairs_as_wilcox_not_zsplit() -> None:
    # three pairs tie exactly (difference 0): "wilcox" drops them before ranking, "zsplit"
    # would rank them and split their ranks between the signs
    d = np.array([0.0, 0.0, 0.0, 1.5, -0.5, 2.0, 3.0, 4.0, -1.0, 2.5, 5.0, 0.7])
    p = signed_rank_p(d)
    assert p == stats.wilcoxon(d, zero_method="wilcox").pvalue
    assert p != pytest.approx(stats.wilcoxon(d, zero_method="zsplit").pvalue, rel=1e-3)
    # independently: the exact distribution of W+ over the 9 non-zero differences (ranks
    # 1..9, no ties; the negative ones, 0.5 and 1, have ranks 1 and 3: W+ = 45 - 4 = 41), all
    # 2^9 sign patterns equally likely
    ranks = np.arange(1, 10)
    w_plus = np.array([ranks[np.array(s, bool)].sum() for s in np.ndindex(*(2,) * 9)])
    exact = 2.0 * min(np.mean(w_plus <= 41), np.mean(w_plus >= 41))
    assert p == pytest.approx(exact, rel=1e-12)


def test_identical_samples_are_indistinguishable() -> None:
    x = np.linspace(1.0, 3.0, 20)
    result = compare(x, x.copy())
    assert result.median_diff == 0.0 and result.ci_low == 0.0 and result.ci_high == 0.0
    assert result.p_value == 1.0
    assert verdict(result.direction, result.p_value, lower_is_better=True) == "indistinguishable"


def test_a_clear_shift_is_better_or_worse_by_the_metric_direction() -> None:
    rng = np.random.default_rng(11)
    base = rng.normal(10.0, 1.0, 20)
    lower = base - 0.5 + rng.normal(0.0, 0.05, 20)  # paired: 0.5 lower on every seed
    result = compare(lower, base, seed=1)
    assert result.p_value == pytest.approx(2.0 / 2**20, rel=1e-9)  # all 20 signs agree
    assert result.ci_low <= result.median_diff <= result.ci_high < 0.0
    assert result.median_diff == pytest.approx(-0.5, abs=0.05)
    assert verdict(result.direction, result.p_value, lower_is_better=True) == "better"
    assert verdict(result.direction, result.p_value, lower_is_better=False) == "worse"
    assert verdict(result.direction, 0.05, lower_is_better=True) == "indistinguishable"


def test_a_deterministic_baseline_is_compared_by_its_single_value() -> None:
    x = np.array([1.0, 2.0, 3.0, 4.0, 6.0, 7.0, 8.0])
    one = compare(x, 5.0)
    assert one.deterministic_baseline
    # the one-sample signed-rank test of x - 5 about 0, and the median of x - 5
    expected = stats.wilcoxon(x - 5.0).pvalue
    assert one.p_value == pytest.approx(expected, rel=1e-12)
    assert one.median_diff == -1.0
    # the same as a paired comparison with the value repeated on every seed
    paired = compare(x, np.full(7, 5.0))
    assert (paired.p_value, paired.median_diff) == (one.p_value, one.median_diff)
    with pytest.raises(ValueError, match="one value per seed"):
        compare(x, [1.0, 2.0])


# --- comparisons.csv rows ------------------------------------------------------------------------


def _records(
    shift: float, *, pid_seeds=EVALUATION_SEEDS, noise: float = 0.001
) -> list[dict[str, object]]:
    rng = np.random.default_rng(5)
    rows: list[dict[str, object]] = []
    for s in EVALUATION_SEEDS:
        for joint in (1, 2):
            base = 1.0 + 0.1 * rng.normal()
            rows.append(dict(scenario="max-load", controller="ckf-nnpid", joint=joint, seed=s,
                             e_ss_deg=base, recovery_time_s=math.nan))  # fmt: skip
            rows.append(dict(scenario="max-load", controller="nnpid-ac", joint=joint, seed=s,
                             e_ss_deg=base + shift * joint + noise * rng.normal(),
                             recovery_time_s=math.nan))  # fmt: skip
    for s in pid_seeds:
        for joint in (1, 2):
            rows.append(dict(scenario="max-load", controller="pid", joint=joint, seed=s,
                             e_ss_deg=0.9, recovery_time_s=math.nan))  # fmt: skip
    return rows


def test_comparison_rows_give_a_verdict_per_joint_and_baseline() -> None:
    rows = comparison_rows(_records(-0.3, pid_seeds=(0,)))
    assert all(tuple(r) == COMPARISON_COLUMNS for r in rows)
    # recovery_time_s is NaN everywhere: it does not apply and gets no row
    assert {r["metric"] for r in rows} == {"e_ss_deg"}
    by = {(r["joint"], r["baseline"]): r for r in rows}
    assert set(by) == {(1, "ckf-nnpid"), (2, "ckf-nnpid"), (1, "pid"), (2, "pid")}
    # 0.3 and 0.6 lower than CKF-NNPID on every seed: better, Holm over the family of 4
    for joint in (1, 2):
        r = by[(joint, "ckf-nnpid")]
        assert r["verdict"] == "better"
        assert r["median_diff"] == pytest.approx(-0.3 * joint, abs=0.01)
        assert r["p_value"] == pytest.approx(2.0 / 2**20, rel=1e-9)
    # the deterministic PID (one seed) at 0.9: joint 2 (about 0.4) is better, joint 1
    # (about 0.7) too; the Holm values are the family's
    p = [r["p_value"] for r in rows]
    np.testing.assert_allclose([r["p_holm"] for r in rows], holm(p), rtol=1e-12)
    assert by[(2, "pid")]["verdict"] == "better"


def test_comparison_rows_mark_a_worse_controller_and_equal_ones() -> None:
    worse = comparison_rows(_records(+0.3), baselines=["ckf-nnpid"])
    assert [r["verdict"] for r in worse] == ["worse", "worse"]
    same = comparison_rows(_records(0.0, noise=0.0), baselines=["ckf-nnpid"])
    # equal on every seed: inside the 0.05 deg margin of e_ss, so shown equal (TOST)
    assert [r["verdict"] for r in same] == ["equivalent", "equivalent"]
    # d = 0 on every seed: both one-sided tests see 20 tied values 0.05 deg off the margin
    expected = stats.wilcoxon(np.full(20, 0.05), alternative="greater").pvalue
    assert [r["tost_p"] for r in same] == pytest.approx([expected, expected], rel=1e-12)


def test_missing_values_count_as_worse_than_any_number() -> None:
    records = _records(0.0, noise=0.0)
    for r in records:  # NNPID-AC never settles on joint 1
        if r["controller"] == "nnpid-ac" and r["joint"] == 1:
            r["e_ss_deg"] = math.nan
    rows = comparison_rows(records, baselines=["ckf-nnpid"])
    j1 = next(r for r in rows if r["joint"] == 1)
    assert j1["median_diff"] == math.inf and j1["verdict"] == "worse"


def test_comparison_rows_refuse_unpaired_seeds_and_unknown_names() -> None:
    with pytest.raises(ValueError, match="no run for seed"):
        comparison_rows(_records(0.0, pid_seeds=EVALUATION_SEEDS[:5]))
    with pytest.raises(ValueError, match="no rows for controller"):
        comparison_rows(_records(0.0), controller="lqr")
    with pytest.raises(ValueError, match="unknown metric"):
        comparison_rows(_records(0.0), metrics=["happiness"])
    duplicated = _records(0.0) + _records(0.0)[:1]
    with pytest.raises(ValueError, match="two rows"):
        comparison_rows(duplicated)


def test_every_metrics_csv_column_has_a_direction() -> None:
    # every metric but the learners' diagnostics, which are reported, not compared
    assert set(METRIC_COLUMNS) - set(DIAGNOSTIC_COLUMNS) == set(LOWER_IS_BETTER)


def _holm_by_hand(p: list[float]) -> list[float]:
    """Holm's step-down, written out: the i-th smallest times (m - i), running maximum, <= 1."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (m - rank) * p[i])
        out[i] = min(1.0, running)
    return out


def test_the_holm_family_is_one_scenario_and_metric_not_the_whole_scenario() -> None:
    records = _records(-0.3, pid_seeds=(0,))
    rng = np.random.default_rng(11)
    for r in records:  # a second metric with its own, different p-values
        r["overshoot_pct"] = float(r["e_ss_deg"]) * 2.0 + rng.normal()
    rows = comparison_rows(records, metrics=["e_ss_deg", "overshoot_pct"], n_resamples=200)
    assert {r["metric"] for r in rows} == {"e_ss_deg", "overshoot_pct"}
    for metric in ("e_ss_deg", "overshoot_pct"):
        family = [r for r in rows if r["metric"] == metric]
        assert len(family) == 4  # 2 joints x 2 baselines
        expected = _holm_by_hand([float(r["p_value"]) for r in family])
        np.testing.assert_allclose([r["p_holm"] for r in family], expected, rtol=1e-12)
    # and the table is one where the wider family (the whole scenario, 8 tests) differs
    wide = _holm_by_hand([float(r["p_value"]) for r in rows])
    assert not np.allclose([r["p_holm"] for r in rows], wide, rtol=1e-6)


def _bootstrap_before(x: np.ndarray, n_resamples: int, seed: int) -> tuple[float, float, float]:
    """bootstrap_median_ci as it was: every resample sorted, the medians sorted."""

    def medians(a: np.ndarray) -> np.ndarray:
        s = np.sort(a, axis=-1)
        n = s.shape[-1]
        if n % 2:
            return s[..., n // 2]
        lo, hi = s[..., n // 2 - 1], s[..., n // 2]
        with np.errstate(invalid="ignore"):
            return np.where(lo == hi, lo, 0.5 * (lo + hi))

    idx = np.random.default_rng(seed).integers(0, x.size, size=(n_resamples, x.size))
    m = np.sort(medians(x[idx]))
    lo_k, hi_k = math.ceil(n_resamples * 0.025 - 1e-9), math.ceil(n_resamples * 0.975 - 1e-9)
    return float(medians(x[None, :])[0]), float(m[lo_k - 1]), float(m[hi_k - 1])


def test_the_bootstrap_interval_is_the_row_sorts_one_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    for i in range(300):
        n = int(rng.integers(1, 26))
        kind = i % 4
        x = np.round(rng.normal(size=n), 1) if kind else rng.normal(size=n)
        if kind == 2:
            x[rng.random(n) < 0.3] = math.inf
            x[rng.random(n) < 0.2] = -math.inf
        if kind == 3:
            x = rng.choice([0.0, -0.0, 1.0, -1.0], size=n) if i % 8 == 3 else np.full(n, x[0])
        ci = bootstrap_median_ci(x, n_resamples=1000, seed=i)
        got = np.array([ci.median, ci.low, ci.high])
        expected = np.array(_bootstrap_before(x, 1000, i))
        assert np.array_equal(got.view(np.int64), expected.view(np.int64)), x


def test_a_cached_row_is_the_computed_one_and_a_changed_value_is_computed_again() -> None:
    from nnpid_cosim.analysis.comparisons import clear_row_cache

    records = _records(-0.3)
    clear_row_cache()
    first = comparison_rows(records, n_resamples=500)
    again = comparison_rows(records, n_resamples=500)  # every row from the cache
    clear_row_cache()
    assert first == again == comparison_rows(records, n_resamples=500)
    changed = [dict(r) for r in records]
    for r in changed:  # NNPID-AC 0.1 lower on joint 1, every seed
        if r["controller"] == "nnpid-ac" and r["joint"] == 1:
            r["e_ss_deg"] = float(r["e_ss_deg"]) - 0.1  # type: ignore[arg-type]
    moved = {(r["joint"], r["baseline"]): r for r in comparison_rows(changed, n_resamples=500)}
    kept = {(r["joint"], r["baseline"]): r for r in first}
    shift = moved[(1, "ckf-nnpid")]["median_diff"] - kept[(1, "ckf-nnpid")]["median_diff"]
    assert shift == pytest.approx(-0.1, abs=1e-12)
    assert moved[(2, "ckf-nnpid")] == kept[(2, "ckf-nnpid")]


def test_comparisons_on_workers_are_the_ones_in_process_bit_for_bit() -> None:
    from nnpid_cosim.analysis.comparisons import clear_row_cache
    from nnpid_cosim.analysis.resampling import clear_resample_cache
    from nnpid_cosim.experiments.parallel_comparisons import comparison_rows_of

    def two_scenarios(shift: float) -> list[dict[str, object]]:
        rows = _records(shift)
        return rows + [{**r, "scenario": "no-load", "e_ss_deg": float(r["e_ss_deg"]) * 0.5}
                       for r in _records(shift + 0.05)]  # fmt: skip

    tasks = [(two_scenarios(shift), {"setting": "paper", "replicate": k})
             for k, shift in enumerate((-0.3, 0.0, 0.2))]  # fmt: skip
    tasks.append((two_scenarios(0.1), {"family": ("metric",), "setting": "whole"}))
    clear_row_cache()
    clear_resample_cache()
    # the reference: each call whole, in this process, one after the other
    alone = [comparison_rows(rows, **options) for rows, options in tasks]
    clear_row_cache()
    in_process = comparison_rows_of(tasks, jobs=1)  # scenario by scenario
    clear_row_cache()
    pooled = comparison_rows_of(tasks, jobs=2)
    assert [len(rows) for rows in pooled] == [len(rows) for rows in alone]
    assert all(len(rows) == 8 for rows in alone)  # 2 scenarios x 2 joints x 2 baselines
    for found in (in_process, pooled):
        for a, b in zip(alone, found, strict=True):
            for x, y in zip(a, b, strict=True):
                assert x.keys() == y.keys()
                for key in x:
                    if isinstance(x[key], float):
                        assert np.float64(x[key]).view(np.int64) == np.float64(y[key]).view(
                            np.int64
                        )
                    else:
                        assert x[key] == y[key], key
    assert {r["replicate"] for r in pooled[2]} == {2}
    with pytest.raises(ValueError, match=r"jobs must be an integer >= 1, got 0"):
        comparison_rows_of(tasks, jobs=0)
