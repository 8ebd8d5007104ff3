"""The figures of a sweep are the same files whoever draws them: this process or the sweep's
workers (``write_summary(..., pool)``)."""

from __future__ import annotations

import shutil

import pytest
from sweep_helpers import _spec

from nnpid_cosim.experiments.sweep import write_summary
from nnpid_cosim.experiments.sweep.engines import WorkerPool
from nnpid_cosim.experiments.sweep.figures import figure_jobs

pytest.importorskip("pyarrow.parquet")


def _figures(files: dict) -> dict[str, bytes]:
    return {name: path.read_bytes() for name, path in files.items() if name.endswith(".png")}


def test_the_workers_draw_the_same_figure_files(reference, tmp_path):
    out, _ = reference
    spec = _spec()
    here, there = tmp_path / "here", tmp_path / "there"
    shutil.copytree(out, here)
    shutil.copytree(out, there)
    drawn_here = write_summary(here, spec)
    with WorkerPool(2) as pool:
        pool.executor()  # the workers of a sweep that has run
        assert pool.running
        drawn_there = write_summary(there, spec, pool=pool)
    assert list(drawn_there) == list(drawn_here)  # the same files, listed in the same order
    assert sorted(_figures(drawn_here)) == sorted(j.name for j in figure_jobs(spec))
    assert {j.variable for j in figure_jobs(spec)} == {None, "payload", "nnpid-ac.q"}
    assert _figures(drawn_there) == _figures(drawn_here)
    for name in ("summary.md", "summary.csv", "summary_overall.csv"):
        assert (there / name).read_bytes() == (here / name).read_bytes()
