"""How long the comparisons of a reproduce output take: before (scipy per sample) and after.

``comparison_rows`` on the rows of a ``metrics.csv`` (every scenario, joint, metric and
baseline of the registered settings, as ``reproduce`` computes them), three ways:

- **before**: the definitions of before the cache, kept here as the reference: every
  signed-rank p-value a call of ``scipy.stats.wilcoxon`` (one for ``signed_rank_p``, two for
  ``tost_p``), every bootstrap interval by sorting each of the 10,000 resamples;
- **after, cold**: the package's code with empty caches;
- **after, warm**: the same call again (the caches filled: what a second tuned setting that
  shares cells with the first costs).

The rows of the three are checked equal (the same floats). Times are process CPU time
(``time.process_time``), so a loaded machine inflates them less than wall time.

``--pairs OUT`` times the seven calls of a full ``reproduce`` output ``OUT`` (the
registered settings, and each ``OUT/settings/<setting>-<replicate>/`` with the main
campaign's rows of the controllers it does not hold) two ways: each call whole, one after
the other, in this process (``whole``); and
:func:`~nnpid_cosim.experiments.parallel_comparisons.comparison_rows_of`, scenario by
scenario, in this process (``jobs=1``: CPU time) and on two workers (``jobs=2``: wall
time). The rows of the three are checked equal.

Usage::

    python benchmarks/bench_statistics.py QUICK/metrics.csv FULL/metrics.csv [--skip-before]
    python benchmarks/bench_statistics.py --pairs FULL
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from machine import machine_description  # noqa: E402
from scipy import stats  # noqa: E402

from nnpid_cosim.analysis import comparisons, equivalence, paired, signed_rank  # noqa: E402
from nnpid_cosim.analysis.tables import load_metrics  # noqa: E402


def _scipy_p(d: np.ndarray, alternative: str = "two-sided") -> float:
    """The reference signed-rank p-value: scipy called on every sample."""
    return float(stats.wilcoxon(d, zero_method="wilcox", alternative=alternative).pvalue)


def _bootstrap_before(
    x: Any, *, n_resamples: int = 10_000, confidence: float = 0.95, seed: Any = 0
) -> paired.MedianInterval:
    """The reference bootstrap interval: every resample sorted, then the medians."""
    arr = np.asarray(x, dtype=float)
    idx = np.random.default_rng(seed).integers(0, arr.size, size=(n_resamples, arr.size))
    medians = np.sort(paired._medians(arr[idx]))
    alpha = 1.0 - confidence
    lo_k = max(1, math.ceil(n_resamples * alpha / 2.0 - 1e-9))
    hi_k = min(n_resamples, math.ceil(n_resamples * (1.0 - alpha / 2.0) - 1e-9))
    return paired.MedianInterval(
        median=float(paired._medians(arr[None, :])[0]),
        low=float(medians[lo_k - 1]),
        high=float(medians[hi_k - 1]),
        n=int(arr.size),
        n_resamples=n_resamples,
        confidence=confidence,
    )


def _clear() -> None:
    signed_rank.clear_cache()
    comparisons.clear_row_cache()


def _compare(rows: Sequence[dict[str, object]]) -> list[dict[str, object]]:
    return comparisons.comparison_rows(rows, plant="analytical")


def _timed(rows: Sequence[dict[str, object]]) -> tuple[float, list[dict[str, object]]]:
    start = time.process_time()
    out = _compare(rows)
    return time.process_time() - start, out


def _before(rows: Sequence[dict[str, object]]) -> tuple[float, list[dict[str, object]]]:
    """comparison_rows with the reference definitions patched in (restored after)."""
    saved = (paired.signed_rank_pvalue, equivalence.signed_rank_pvalue, paired.bootstrap_median_ci)
    paired.signed_rank_pvalue = equivalence.signed_rank_pvalue = _scipy_p
    paired.bootstrap_median_ci = _bootstrap_before
    try:
        _clear()
        return _timed(rows)
    finally:
        paired.signed_rank_pvalue, equivalence.signed_rank_pvalue = saved[:2]
        paired.bootstrap_median_ci = saved[2]
        _clear()


def _same(a: list[dict[str, object]], b: list[dict[str, object]]) -> bool:
    def key(v: object) -> object:
        return "nan" if isinstance(v, float) and math.isnan(v) else v

    return [[key(v) for v in r.values()] for r in a] == [[key(v) for v in r.values()] for r in b]


def _pair_tasks(out: Path) -> list[tuple[list[dict[str, object]], dict[str, object]]]:
    """The registered settings' call and one per stored setting-replicate pair of ``out``."""
    from nnpid_cosim.experiments.settings_runs import NOT_IN_PAIRS

    main_rows = load_metrics(out / "metrics.csv")
    tasks = [(main_rows, {"plant": "analytical", "setting": "registered"})]
    for folder in sorted((out / "settings").glob("*-*")):
        own = load_metrics(folder / "metrics.csv")
        names = {r["controller"] for r in own} | NOT_IN_PAIRS
        rows = own + [r for r in main_rows if r["controller"] not in names]
        tasks.append((rows, {"plant": "analytical", "setting": folder.name}))
    return tasks


def _pairs(out: Path) -> None:
    """Print the times of the pairs' comparisons of a reproduce output (module docstring)."""
    from nnpid_cosim.analysis.resampling import clear_resample_cache
    from nnpid_cosim.experiments.parallel_comparisons import comparison_rows_of

    tasks = _pair_tasks(out)
    _clear()
    clear_resample_cache()
    start = time.process_time()
    whole = [_compare_with(rows, options) for rows, options in tasks]
    whole_s = time.process_time() - start
    _clear()
    start = time.process_time()
    serial = comparison_rows_of(tasks, jobs=1)
    serial_s = time.process_time() - start
    _clear()
    start = time.perf_counter()
    pooled = comparison_rows_of(tasks, jobs=2)
    pooled_s = time.perf_counter() - start
    for a, b, c in zip(whole, serial, pooled, strict=True):
        if not (_same(a, b) and _same(a, c)):
            raise SystemExit("the rows computed scenario by scenario differ from the whole calls'")
    n = sum(len(rows) for rows in whole)
    print("| calls | comparison rows | whole, CPU (s) | by scenario, CPU (s) | jobs=2, wall (s) |")
    print("|---|---|---|---|---|")
    print(f"| {len(tasks)} | {n:,} | {whole_s:.1f} | {serial_s:.1f} | {pooled_s:.1f} |")


def _compare_with(rows: Sequence[dict[str, object]], options: dict[str, object]) -> list:
    return comparisons.comparison_rows(rows, **options)  # type: ignore[arg-type]


def main(argv: Sequence[str] | None = None) -> None:
    """Print the times of the comparisons of each metrics table given."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", nargs="*", type=Path, help="metrics.csv files")
    parser.add_argument("--skip-before", action="store_true", help="only the new code")
    parser.add_argument("--pairs", type=Path, help="a full reproduce output folder")
    args = parser.parse_args(argv)
    print(machine_description())
    if args.pairs is not None:
        _pairs(args.pairs)
        return
    print("| metrics.csv | rows in | comparisons | before (s) | after, cold (s) | warm (s) |")
    print("|---|---|---|---|---|---|")
    for path in args.metrics:
        rows = load_metrics(path)
        _clear()
        cold, after = _timed(rows)
        warm, again = _timed(rows)
        assert _same(after, again)
        before_text = "-"
        if not args.skip_before:
            before, reference = _before(rows)
            if not _same(after, reference):
                raise SystemExit(f"{path}: the rows differ from the reference definitions")
            before_text = f"{before:.1f}"
        print(f"| {path} | {len(rows)} | {len(after)} | {before_text} | {cold:.1f} | {warm:.2f} |")


if __name__ == "__main__":
    main()
