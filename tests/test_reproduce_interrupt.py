"""Ctrl-C after the runs of ``nnpid-cosim reproduce``: while it solves the physical-limit
problems or writes its outputs.

The interrupt is a real SIGINT sent by the process to itself at a chosen point (a patched
writer), once in a subprocess, whose whole stderr is read, and once in process. Expected:
one line naming what was interrupted and what was written, exit status 130, no traceback,
no half-written file, and ``--resume`` then writes every output without running again.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import pytest

from nnpid_cosim.analysis import physical_limit
from nnpid_cosim.analysis.atomic import atomic_path, atomic_write_text
from nnpid_cosim.analysis.figures import save_figure
from nnpid_cosim.cli import main
from nnpid_cosim.commands.reproduce import _interrupted_message, _snapshot
from nnpid_cosim.experiments import physical_limits

ARGS = ["reproduce", "--quick", "--scenarios", "no-load", "--controllers", "pid",
        "--jobs", "1"]  # fmt: skip
RESUME_LINE = (
    "every run is in the store: rerun with --resume to write the outputs without running again"
)


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A reproduce folder whose one run (no-load, pid) and outputs are complete."""
    out = tmp_path_factory.mktemp("finished")
    assert main([*ARGS, "--no-limit", "--out", str(out)]) == 0
    return out


@pytest.fixture
def folder(finished, tmp_path) -> Path:
    """A copy of ``finished`` to interrupt."""
    copy = tmp_path / "out"
    shutil.copytree(finished, copy)
    return copy


def _partials(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.name.endswith(".partial")]


def test_sigint_while_writing_the_figures_ends_cleanly_and_resume_finishes(
    folder, finished, capsys
):
    driver = textwrap.dedent(
        """
        import os, signal, sys
        import nnpid_cosim.analysis.figures as figures
        from nnpid_cosim.cli import main

        original, calls = figures.save_figure, []

        def save_figure(fig, stem, **kw):
            calls.append(stem)
            if len(calls) == 2:  # the first figure is written, then Ctrl-C
                os.kill(os.getpid(), signal.SIGINT)
            return original(fig, stem, **kw)

        figures.save_figure = save_figure
        sys.exit(main(sys.argv[1:]))
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", driver, *ARGS, "--no-limit", "--resume", "--out", str(folder)],
        capture_output=True, text=True, timeout=600,
        # SIGINT with Python's default handling also in a child of a shell job
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last == (
        "nnpid-cosim reproduce: interrupted while writing the outputs: written: table1.md, "
        f"2 file(s) in figures/ (not report.md, run.json); {RESUME_LINE}"
    )
    # nothing half-written, nothing that looks complete
    assert not (folder / "report.md").exists() and not (folder / "run.json").exists()
    assert _partials(folder) == []
    for png in (folder / "figures").glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for pdf in (folder / "figures").glob("*.pdf"):
        assert pdf.read_bytes().rstrip().endswith(b"%%EOF")
    # --resume runs nothing and writes every output
    assert main([*ARGS, "--no-limit", "--resume", "--out", str(folder)]) == 0
    assert "0 runs in" in (out := capsys.readouterr().out) and "(1 already done)" in out
    info = json.loads((folder / "run.json").read_text())
    assert info["skipped_on_resume"] == 1 and not info["interrupted"]
    assert (folder / "report.md").read_text() == (finished / "report.md").read_text()
    assert (folder / "table1.md").read_text() == (finished / "table1.md").read_text()
    assert _partials(folder) == []


def test_ctrl_c_while_the_limits_are_solved_stops_reproduce_and_ends_the_solver(
    folder, monkeypatch, capsys
):
    class Solving:  # the limits' worker still solving when Ctrl-C comes
        cancelled = False

        def result(self):
            os.kill(os.getpid(), signal.SIGINT)  # the guard raises KeyboardInterrupt here
            raise AssertionError("Ctrl-C did not stop the wait for the limits")

        def cancel(self):
            Solving.cancelled = True

    monkeypatch.setattr(physical_limits, "start_physical_limits", lambda scenarios: Solving())
    table1 = (folder / "table1.md").read_text()
    assert main([*ARGS, "--resume", "--out", str(folder)]) == 130
    err = capsys.readouterr().err
    assert err.strip() == (
        "nnpid-cosim reproduce: interrupted while solving the physical-limit problems: "
        f"nothing written yet; {RESUME_LINE}"
    )
    assert (folder / "table1.md").read_text() == table1  # untouched
    assert not (folder / "report.md").exists() and not (folder / "run.json").exists()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_the_limits_solved_by_their_worker_are_the_ones_solved_here(capsys):
    pending = physical_limits.start_physical_limits(["small-step", "sine-tracking"])
    found = pending.result()
    assert found == physical_limits.physical_limits(["small-step", "sine-tracking"])
    assert set(found) == {"small-step"} and 0.01 < found["small-step"] < 1.0  # s; no step
    cancelled = physical_limits.start_physical_limits(["no-load", "max-load"])
    workers = list(cancelled._pool._processes.values())
    cancelled.cancel()  # ends the worker at once, whatever it was solving
    assert workers and all(not p.is_alive() for p in workers)


def test_a_failed_limit_is_nan_and_named_and_the_others_are_kept(monkeypatch, capsys):
    real = physical_limit.minimum_time

    def failing_for_the_payload(q0, q_ref, params, *args, **kwargs):
        if params.payload > 0.0:
            raise RuntimeError("IPOPT did not solve the minimum-time problem")
        return real(q0, q_ref, params, *args, **kwargs)

    monkeypatch.setattr(physical_limit, "minimum_time", failing_for_the_payload)
    found = physical_limits.physical_limits(["small-step", "max-load"])
    assert found["small-step"] > 0.01 and found["max-load"] != found["max-load"]  # NaN
    assert capsys.readouterr().err.strip() == (
        "physical limit of max-load failed: IPOPT did not solve the minimum-time problem"
    )


def test_the_message_after_an_interrupted_campaign_says_runs_are_missing(tmp_path):
    (tmp_path / "figures").mkdir()
    before = _snapshot(tmp_path)
    atomic_write_text(tmp_path / "table1.md", "x")
    atomic_write_text(tmp_path / "report.md", "x")
    message = _interrupted_message(tmp_path, "writing the outputs", before, False)
    assert message == (
        "interrupted while writing the outputs: written: report.md, table1.md (not run.json); "
        "the finished runs are in the store: rerun with --resume to run the others and write "
        "the outputs"
    )


def test_an_interrupted_atomic_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "table1.md"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("half of the ne")
        raise KeyboardInterrupt
    assert target.read_text() == "old" and _partials(tmp_path) == []
    atomic_write_text(target, "new")
    assert target.read_text() == "new" and _partials(tmp_path) == []


def test_an_interrupted_figure_keeps_the_complete_old_one(tmp_path, monkeypatch):
    fig = plt.figure()
    fig.gca().plot([0, 1], [0, 1])
    first = save_figure(fig, tmp_path / "f")
    old = {p.name: p.read_bytes() for p in first}

    def interrupted(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    fig = plt.figure()
    monkeypatch.setattr(type(fig), "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_figure(fig, tmp_path / "f")
    assert {p.name: p.read_bytes() for p in first} == old
    assert _partials(tmp_path) == []


def test_a_campaign_interrupted_during_the_runs_exits_130_like_sweep(tmp_path, monkeypatch,
                                                                      capsys):  # fmt: skip
    import dataclasses

    from nnpid_cosim.experiments import sweep

    real = sweep.run_campaign

    def interrupted_campaign(*args, **kwargs):  # the runs stop as after one Ctrl-C
        return dataclasses.replace(real(*args, **kwargs), interrupted=True)

    monkeypatch.setattr(sweep, "run_campaign", interrupted_campaign)
    assert main([*ARGS, "--no-limit", "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert "interrupted: finished runs are kept; rerun with --resume" in err
    assert json.loads((tmp_path / "run.json").read_text())["interrupted"] is True
