"""What a sweep writes and shows: the summary statistics, the command's output and
traces, and the progress bar."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from sweep_helpers import _spec

from nnpid_cosim.analysis.registry import METRICS
from nnpid_cosim.experiments.sweep import (
    ResultStore,
    expand,
    percentile,
    summarize_sweep,
)

pq = pytest.importorskip("pyarrow.parquet")


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------


def test_percentile_counts_nan_as_worst():
    values = [3.0, 1.0, 2.0, 5.0]
    for q in (0, 5, 25, 50, 95, 100):
        assert percentile(values, q) == np.percentile(values, q)
    assert percentile([1.0, 2.0, math.nan], 50) == 2.0
    assert percentile([1.0, 2.0, math.nan], 25) == 1.5
    assert percentile([1.0, 2.0, math.nan], 75) == math.inf
    assert percentile([1.0, math.nan], 50) == math.inf
    assert math.isnan(percentile([], 50))


#: metrics NaN in most runs of this sweep: the per-move IAE and the learners' diagnostics
_RARE = {*(f"iae_move{i}_deg_s" for i in range(1, 6)), "critic_share", "negative_kp_time_s"}


def test_summary_statistics_match_numpy_on_the_stored_rows(reference, tmp_path):
    out, _ = reference
    spec = _spec()
    from nnpid_cosim.experiments.sweep import write_summary

    files = write_summary(out, spec)
    rows = ResultStore(out).read_results().to_pylist()
    with open(files["summary.csv"], newline="") as handle:
        summary = list(csv.DictReader(handle))
    by = ["controller", "scenario", "payload", "nnpid-ac.q", "joint"]
    assert list(summary[0])[: len(by) + 1] == [*by, "metric"]
    assert len(summary) == (2 + 4) * 4 * len(METRICS)  # conditions x joints x metrics
    checked = 0
    for s in summary:
        sel = [
            r for r in rows
            if r["controller"] == s["controller"] and r["scenario"] == s["scenario"]
            and r["payload"] == float(s["payload"]) and r["joint"] == int(s["joint"])
            and (r["nnpid-ac.q"] is None if s["nnpid-ac.q"] == ""
                 else r["nnpid-ac.q"] == float(s["nnpid-ac.q"]))
        ]  # fmt: skip
        values = np.array([r[s["metric"]] for r in sel], dtype=float)
        assert int(s["n"]) == len(sel) == 2
        if np.all(np.isfinite(values)):
            assert float(s["median"]) == np.median(values)
            assert float(s["p5"]) == np.percentile(values, 5)
            assert float(s["p95"]) == np.percentile(values, 95)
            assert float(s["worst"]) == np.max(values)
            checked += s["metric"] not in _RARE
        else:
            assert float(s["worst"]) == math.inf
            assert int(s["n_undefined"]) == int(np.sum(np.isnan(values)))
    # most cells are numbers (not counting the per-move IAE of repeated-steps and the
    # learners' diagnostics, NaN in most runs here)
    assert checked >= sum(s["metric"] not in _RARE for s in summary) // 2
    # the pooled table: every condition of a controller together
    overall = summarize_sweep(rows, ["controller", "joint"])
    iae = {(o["controller"], o["joint"]): o for o in overall if o["metric"] == "iae_deg_s"}
    ac2 = [r["iae_deg_s"] for r in rows if r["controller"] == "nnpid-ac" and r["joint"] == 2]
    assert iae[("nnpid-ac", 2)]["n"] == 8
    assert iae[("nnpid-ac", 2)]["p95"] == np.percentile(ac2, 95)
    # Markdown and figures
    text = files["summary.md"].read_text()
    assert text.startswith("# Sweep small: summary")
    assert "## IAE (deg s)" in text and "| NNPID-AC | no-load | 2 | 1e-05 |" in text
    for name in ("distribution_iae_deg_s.png", "iae_deg_s_vs_payload.png",
                 "iae_deg_s_vs_nnpid-ac_q.png"):  # fmt: skip
        assert files[name].stat().st_size > 10_000


# --------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------


def test_cli_sweep_with_traces(sweep_command, tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(
        'controllers = ["pid"]\nscenarios = ["disturbance"]\nseeds = [3]\n'
        "[run]\nt_end = 0.2\ntraces = true\n[grid]\ndisturbance_start = [0.05, 0.1]\n"
        '[summary]\nmetrics = ["overshoot_pct"]\njoints = [1]\n'
    )
    out = tmp_path / "out"
    assert sweep_command(["sweep", str(spec), "--out", str(out), "--dry-run"]) == 0
    assert "2 runs (pid: 2)" in capsys.readouterr().out and not out.exists()
    assert sweep_command(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 0
    captured = capsys.readouterr()
    assert "2 runs in the spec: 0 already done, 2 run now" in captured.out
    assert "runs/s" in captured.err
    ids = ResultStore(out).done_ids()
    for run_id in ids:
        with open(out / "traces" / f"{run_id}.csv") as handle:
            assert handle.readline().strip() == "t,r1,r2,r3,r4,q1,q2,q3,q4,u1,u2,u3,u4"
            assert len(handle.readlines()) == 201
    info = json.loads((out / "sweep.json").read_text())
    assert info["complete"] and info["ran"] == 2 and info["engine"] == "in process"
    assert (out / "spec.toml").read_text() == spec.read_text()
    # a second session without --resume is a usage error; with it, nothing to do
    assert sweep_command(["sweep", str(spec), "--out", str(out), "--jobs", "1"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert sweep_command(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    assert "2 already done, 0 run now" in capsys.readouterr().out


def test_progress_bar_on_a_terminal():
    from nnpid_cosim.experiments.sweep import RunResult
    from nnpid_cosim.experiments.sweep.progress import Progress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    meter = Progress(4, stream)
    config = expand(_spec())[0]
    for status in ("ok", "diverged", "failed", "ok"):
        meter.update(RunResult(config, status))
    text = stream.getvalue()
    assert text.count("\r[") == 4 and text.endswith("\n")
    assert "[##############################] 4/4 runs 100.0%" in text
    assert "runs/s" in text and "left" in text and "(1 diverged, 1 failed)" in text
