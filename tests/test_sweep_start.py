"""A fast start of a sweep: importing the sweep pipeline (what ``nnpid-cosim sweep`` and the
workers' fork server import before the first run) loads neither scipy.stats, matplotlib nor
pandas (about a second each on the reference machine; each is imported where it is used:
the signed-rank tests, the figures, pyarrow's first array). The times are measured in
benchmarks/bench_modes.py, not here."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("scipy.stats", "matplotlib", "pandas")


def _loaded(code: str) -> str:
    probe = f"{code}; import sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_importing_the_sweep_loads_none_of_them():
    code = "import nnpid_cosim.experiments.sweep, nnpid_cosim.experiments.scenarios"
    assert _loaded(code) == "[]"


def test_the_signed_rank_p_value_still_comes_from_scipy():
    import numpy as np
    from scipy import stats

    from nnpid_cosim.analysis.paired import signed_rank_p
    from nnpid_cosim.analysis.signed_rank import clear_cache

    d = np.array([0.3, -1.2, 2.5, 0.7, -0.1, 1.9, 0.4])
    clear_cache()
    assert signed_rank_p(d) == float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
