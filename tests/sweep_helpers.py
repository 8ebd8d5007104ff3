"""The small sweep shared by the sweep tests (not a test module): its spec and how two
stores of it are compared."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from nnpid_cosim.experiments.sweep import ResultStore, loads_spec

__all__ = ["SMALL", "VOLATILE", "_assert_bit_identical", "_spec", "_table"]

#: 12 runs: pid 2 payloads x 2 seeds, nnpid-ac 2 payloads x 2 q x 2 seeds.
SMALL = """\
name = "small"
controllers = ["pid", "nnpid-ac"]
scenarios = ["no-load"]
seeds = [1, 2]

[run]
t_end = 0.2

[grid]
payload = [0.0, 2.0]
nnpid-ac.q = [1e-6, 1e-5]

[summary]
metrics = ["iae_deg_s"]
joints = [2]
"""

#: columns that differ between two executions of the same runs (time, process)
VOLATILE = ("wall_time_s", "worker")


def _spec(text: str = SMALL, **kwargs):
    return loads_spec(textwrap.dedent(text), source="spec.toml", **kwargs)


def _table(out: Path):
    table = ResultStore(out).read_results()
    return table.sort_by([("run_id", "ascending"), ("joint", "ascending")])


def _assert_bit_identical(a, b) -> None:
    """Every column but the volatile ones equal, floats compared as bit patterns."""
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        if name in VOLATILE:
            continue
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype == np.float64:
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), name
        else:
            assert list(x) == list(y), name
