"""Bounds at the edge: a run or a campaign too large is refused before it starts, with the
numbers, instead of numpy's MemoryError deep inside or a dry run that never answers."""

from __future__ import annotations

import re

import pytest

from nnpid_cosim.blocks import Constant, Gain
from nnpid_cosim.cli import main
from nnpid_cosim.diagram import Diagram, DiagramError
from nnpid_cosim.diagram.bounds import MAX_SAMPLES, check_run_size

DIAGRAM = """connections = ["c.y -> g.u"]
[run]
step = STEP
t_end = T_END
[blocks.c]
type = "Constant"
value = [1.0, 2.0]
[blocks.g]
type = "Gain"
k = 2.0
"""

SPEC = """name = "big"
controllers = ["pid", "nnpid-ac"]
scenarios = ["no-load"]
seeds = SEEDS
[run]
t_end = T_END
"""


def _gain(step: float) -> Diagram:
    d = Diagram(step=step)
    d.add("c", Constant([1.0, 2.0]))
    d.add("g", Gain(2.0))
    d.connect("c.y", "g.u")
    return d


def test_a_run_over_the_sample_limit_is_refused_before_it_starts():
    assert MAX_SAMPLES == 10**8
    with pytest.raises(DiagramError, match=re.escape(
        "the run would have 1e+15 samples (t_end - t0 = 1e+12 s in steps of 0.001 s), over "
        "the limit of 100,000,000 samples; use a longer step or a shorter t_end"
    )):  # fmt: skip
        _gain(1e-3).run(1e12)
    with pytest.raises(DiagramError, match=r"1e\+300 samples \(t_end - t0 = 1 s in steps of "):
        _gain(1e-300).run(1.0)
    with pytest.raises(DiagramError, match=r"t_end - t0 = 1e\+10 s is more steps of 4.94066e-324 s "
                       "than a number can count; use a longer step"):  # fmt: skip
        _gain(5e-324).run(1e10)
    assert check_run_size(1.0, 1e-3, 5) == 1001  # the samples of a run that fits
    with pytest.raises(DiagramError, match="the run would have 1,001 samples .* over the limit"):
        check_run_size(1.0, 1e-3, 5, max_samples=1000)
    with pytest.raises(DiagramError, match=r"would hold .* GiB of samples \(10,000,001 samples of "
                       r"1000000 values, .*\), more than this machine's"):  # fmt: skip
        check_run_size(1e4, 1e-3, 10**6)  # 80 TB: no machine here has that


def test_simulate_refuses_a_diagram_file_over_the_limit_with_exit_2(capsys, tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(DIAGRAM.replace("STEP", "0.001").replace("T_END", "1e12"))
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"nnpid-cosim simulate: error: {path}: ") and "MemoryError" not in err
    assert "the run would have 1e+15 samples (t_end - t0 = 1e+12 s in steps of 0.001 s)" in err


def _spec(tmp_path, seeds: str, t_end: str = "0.2", grid: str = "") -> str:
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.replace("SEEDS", seeds).replace("T_END", t_end) + grid)
    return str(path)


def _dry(capsys, tmp_path, spec: str) -> tuple[int, str, str]:
    status = main(["sweep", spec, "--dry-run", "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    return status, out, err.strip()


def test_sweep_dry_run_refuses_huge_campaigns_and_counts_large_ones_without_expanding(
    capsys, tmp_path, monkeypatch
):
    import importlib

    expand = importlib.import_module("nnpid_cosim.experiments.sweep.expand")  # the module

    status, _, err = _dry(capsys, tmp_path, _spec(tmp_path, "{first = 100, count = 100000000}"))
    assert status == 2 and err.endswith(
        "seeds count = 100,000,000 is over the limit of 10,000,000 runs per campaign (every "
        "seed is at least one run); split the campaign"
    )
    grid = "[grid]\npayload = [0.0, 1.0, 2.0]\n"
    status, _, err = _dry(
        capsys, tmp_path, _spec(tmp_path, "{first = 0, count = 4000000}", grid=grid)
    )
    assert status == 2 and err.endswith(
        "the spec has 24,000,000 runs (2 controller(s) x 1 scenario(s) x 4,000,000 seed(s) x "
        "the grid and random draws), over the limit of 10,000,000 runs per campaign; split it"
    )
    status, _, err = _dry(capsys, tmp_path, _spec(tmp_path, "[1, 2]", t_end="1e9"))
    assert status == 2 and err.endswith(
        "t_end = 1e+09 s is 1,000,000,000,001 samples of 0.001 s per run, over the limit of "
        "100,000,000 samples per run; use a shorter t_end"
    )

    def no_expansion(spec):
        raise AssertionError("a large dry run must not expand the spec")

    monkeypatch.setattr(expand, "iter_configs", no_expansion)
    status, out, _ = _dry(capsys, tmp_path, _spec(tmp_path, "{first = 0, count = 400000}"))
    assert status == 0 and out.startswith(
        "sweep big: at most 800,000 runs (counted from the spec) (pid: 400000, nnpid-ac: 400000)"
    )
    monkeypatch.undo()
    status, out, _ = _dry(capsys, tmp_path, _spec(tmp_path, "[1, 2]"))
    assert status == 0 and out.startswith("sweep big: 4 runs (pid: 2, nnpid-ac: 2)")  # exact
    with pytest.raises(Exception, match="over the limit of 10,000,000 runs"):
        from nnpid_cosim.experiments.sweep import load_spec

        expand.expand(load_spec(_spec(tmp_path, "{first = 0, count = 4000000}", grid=grid)))
