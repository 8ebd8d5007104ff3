"""CLI hygiene: ``nnpid-cosim`` exits 0 on success, 2 on usage errors, 1 on run failures,
with one or two plain lines on stderr (``--debug`` shows the traceback); a run that fails
part-way keeps its samples and an error record; an interrupted ``reproduce`` keeps every
finished run and ``--resume`` skips them."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagram_helpers import NAN_DIAGRAM

from nnpid_cosim.cli import COMMANDS, main

CLI = [sys.executable, "-m", "nnpid_cosim.cli"]


def _err_lines(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.strip()]


def _usage(capsys, argv: list[str]) -> list[str]:
    """Run ``argv``; it must be a usage error (status 2, argparse's or ours), in one line."""
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse: usage line + error line
        status = exc.code
    assert status == 2
    lines = _err_lines(capsys)
    assert len(lines) == 1, lines
    return lines


def _failure(capsys, argv: list[str]) -> list[str]:
    assert main(argv) == 1
    lines = _err_lines(capsys)
    assert 1 <= len(lines) <= 2, lines
    return lines


def test_no_command_is_a_usage_error(capsys):
    (line,) = _usage(capsys, [])
    assert line == (
        f"nnpid-cosim: error: give a command: {', '.join(COMMANDS)} (see nnpid-cosim --help)"
    )
    assert {"reproduce", "simulate", "analyze", "build-fmu"} <= set(COMMANDS)


def test_unknown_options_of_every_command_are_usage_errors(capsys):
    for command in ("reproduce", "simulate", "analyze", "build-fmu"):
        lines = _usage(capsys, [command, "--bogus"])
        assert lines == [
            "nnpid-cosim: error: unrecognized arguments: --bogus (see nnpid-cosim --help)"
        ]


# --------------------------------------------------------------------------- reproduce


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "0"], "nnpid-cosim reproduce: error: --seeds must be >= 1, got 0"),
        (["--jobs", "0"], "nnpid-cosim reproduce: error: --jobs must be >= 1, got 0"),
        (["--controllers", "pid,lqr"], "nnpid-cosim reproduce: error: unknown controller(s) lqr; "
         "accepted: pid, pid-tuned, nnpid, ckf-nnpid, nnpid-ac, nnpid-ac-stroud, pid-search, "
         "computed-torque, lqr-i, nmpc"),
        (["--scenarios", "moon"], "nnpid-cosim reproduce: error: unknown scenario(s) moon; "
         "accepted: no-load, disturbance, max-load, sensor-noise, small-step, point-to-point, "
         "sine-tracking, payload-change, payload-3kg, parameter-mismatch, sensor-spike, "
         "repeated-steps"),
        (["--plant", "lego"], "nnpid-cosim reproduce: error: argument --plant: invalid choice: "
         "'lego' (choose from analytical, fmu) (see nnpid-cosim reproduce --help)"),
    ],
)  # fmt: skip
def test_reproduce_usage_errors(capsys, tmp_path, argv, message):
    (line,) = _usage(capsys, ["reproduce", "--out", str(tmp_path), *argv])
    assert line.replace("'analytical', 'fmu'", "analytical, fmu") == message
    assert not (tmp_path / "metrics.csv").exists()  # nothing was run


def test_reproduce_reports_failed_runs_and_exits_1(capsys, tmp_path, monkeypatch):
    import nnpid_cosim.experiments.scenarios as scenarios
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    class BreaksAt(ArmPlantBlock):  # a plant that fails part-way through the run
        def step(self, t, h, inputs):
            if t >= 0.1 - 1e-12:
                raise RuntimeError("the gearbox jammed")
            super().step(t, h, inputs)

    real = scenarios._plant_block

    def plant_block(plant, scenario, fmu_path):
        block = real(plant, scenario, fmu_path)
        if plant_block.calls == 0:  # only the first run (pid) breaks
            block = BreaksAt(payload=scenario.payload, q0=np.array(scenario.q0))
        plant_block.calls += 1
        return block

    plant_block.calls = 0
    monkeypatch.setattr(scenarios, "_plant_block", plant_block)
    argv = ["reproduce", "--quick", "--no-limit", "--jobs", "1", "--out", str(tmp_path),
            "--scenarios", "no-load", "--controllers", "pid,pid-tuned"]  # fmt: skip
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "2 runs in" in captured.out and "0 diverged, 1 failed" in captured.out
    err = captured.err
    assert "FAILED no-load/pid seed 100: block 'plant' (BreaksAt) failed in step() at " in err
    assert "t = 0.1 s: RuntimeError: the gearbox jammed" in err
    assert f"failed runs: {tmp_path}/failures.json (errors, partial traces)" in err
    (failure,) = json.loads((tmp_path / "failures.json").read_text())
    detail = failure["detail"]
    assert (detail["block"], detail["phase"], detail["cause"]) == ("plant", "step", "RuntimeError")
    assert detail["time_s"] == pytest.approx(0.1) and detail["samples"] == 101
    trace = np.genfromtxt(detail["trace"], delimiter=",", names=True)
    assert len(trace) == 101 and trace["t"][-1] == pytest.approx(0.1)  # kept up to the failure
    with open(tmp_path / "metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["controller"] for r in rows] == ["pid-tuned"] * 4  # the other run carried on
    info = json.loads((tmp_path / "run.json").read_text())
    assert [(r["controller"], r["status"]) for r in info["runs"]] == [
        ("pid", "failed"),
        ("pid-tuned", "ok"),
    ]
    # --resume runs the failed one again (its partial trace is not a finished run)
    monkeypatch.setattr(scenarios, "_plant_block", real)
    assert main([*argv, "--resume"]) == 0
    capsys.readouterr()
    assert not (tmp_path / "failures.json").exists()
    info = json.loads((tmp_path / "run.json").read_text())
    assert [r["controller"] for r in info["runs"]] == ["pid"] and info["skipped_on_resume"] == 1


# --------------------------------------------------------------------------- simulate


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "give a diagram file (DIAGRAM.toml) or --scenario S --controller C"),
        (["--scenario", "moon", "--controller", "pid"],
         "unknown scenario 'moon'; accepted: no-load, disturbance, max-load, sensor-noise"),
        (["--scenario", "no-load", "--controller", "lqr"], "unknown controller 'lqr'; accepted: "),
        (["--scenario", "no-load", "--controller", "pid", "--plant", "lego"],
         "unknown plant 'lego'; accepted: analytical, fmu"),
        (["--scenario", "no-load", "--controller", "pid", "--t-end", "0.0105"],
         "t_end = 0.0105 s is not t0 + a whole number of steps of 0.001 s"),
        (["--scenario", "no-load", "--controller", "pid", "--t-end", "nan"],
         "t_end must be a finite number (s), got nan"),
    ],
)  # fmt: skip
def test_simulate_usage_errors(capsys, argv, message):
    (line,) = _usage(capsys, ["simulate", *argv])
    assert line.startswith("nnpid-cosim simulate: error: ") and message in line


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_simulate_a_failing_diagram_keeps_the_samples_and_an_error_record(capsys, tmp_path):
    diagram = tmp_path / "nan.toml"
    diagram.write_text(NAN_DIAGRAM)
    out = tmp_path / "run.csv"
    first, second = _failure(capsys, ["simulate", str(diagram), "--out", str(out)])
    assert first.startswith(
        "nnpid-cosim simulate: NonFiniteSignalError: non-finite value [inf] at input 'g.u' "
        "(Gain) at t = 0.2 s, coming from 'c.y'"
    )
    record_path = tmp_path / "run.error.json"
    assert second == (
        f"the 3 samples before it are in {out}, the error in {record_path}; run with --debug "
        "for the traceback"
    )
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape[0] == 3 and np.isinf(table[-1, 2])
    record = json.loads(record_path.read_text())
    assert record["error"] == "NonFiniteSignalError" and record["block"] == "g"
    assert (record["port"], record["source"], record["samples"]) == ("u", "c.y", 3)
    assert record["time_s"] == pytest.approx(0.2) and record["complete"] is False
    assert record["csv"] == str(out) and record["diagram"] == str(diagram)
    # without --out the second line says how to keep them
    _, hint = _failure(capsys, ["simulate", str(diagram)])
    assert hint.startswith("give --out CSV to keep the samples before the failure")
    # --debug shows the traceback instead
    from nnpid_cosim.diagram import NonFiniteSignalError

    with pytest.raises(NonFiniteSignalError):
        main(["simulate", str(diagram), "--debug"])
    # a later successful run to the same CSV removes the stale record
    diagram.write_text(NAN_DIAGRAM.replace("1.0e200", "0.5"))
    assert main(["simulate", str(diagram), "--out", str(out)]) == 0
    assert not record_path.exists()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_simulate_a_diverging_scenario_exits_1_with_the_time(capsys, tmp_path, monkeypatch):
    import nnpid_cosim.controllers as controllers

    real = controllers.make_controller
    monkeypatch.setattr(controllers, "make_controller",
                        lambda name, seed=None, **kw: real(name, seed=seed, eta_out=1e12,
                                                           eta_hidden=1e12, **kw))  # fmt: skip
    out = tmp_path / "nnpid.csv"
    argv = ["simulate", "--scenario", "no-load", "--controller", "nnpid", "--t-end", "0.5",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert f"wrote {out}" in captured.out
    first, second = captured.err.strip().splitlines()
    assert first.startswith("nnpid-cosim simulate: the run diverged: block 'controller' "
                            "(GradientNNPID) diverged at t = ")  # fmt: skip
    record = json.loads((tmp_path / "nnpid.error.json").read_text())
    assert record["error"] == "DivergenceError" and record["scenario"] == "no-load"
    assert second == (
        f"the {record['samples']} samples before it are in {out}, the error in "
        f"{tmp_path / 'nnpid.error.json'}"
    )
    assert len(np.loadtxt(out, delimiter=",", skiprows=1)) == record["samples"]


def test_simulate_into_a_closed_pipe_ends_quietly(tmp_path):
    """``nnpid-cosim simulate ... | head``: the reader is gone before the summary is printed."""
    diagram = tmp_path / "ok.toml"
    diagram.write_text(NAN_DIAGRAM.replace("1.0e200", "0.5"))
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to the pipe now fails with EPIPE
    try:
        done = subprocess.run([*CLI, "simulate", str(diagram)], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=60)  # fmt: skip
    finally:
        os.close(write_end)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no BrokenPipeError, no "Exception ignored"


# --------------------------------------------------------------------------- analyze, build-fmu


def test_analyze_run_failure(capsys, tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("a file where the output folder should go\n")
    first, second = _failure(capsys, ["analyze", "--out", str(blocker)])
    assert first == f"nnpid-cosim analyze: FileExistsError: File exists: {blocker}"
    assert second == "run with --debug for the traceback"


def test_build_fmu_run_failure_and_debug(capsys, tmp_path, monkeypatch):
    import nnpid_cosim.fmus.build as build

    monkeypatch.setattr(build.shutil, "which", lambda *a, **k: None)  # no compiler anywhere
    first, _ = _failure(capsys, ["build-fmu", "--out", str(tmp_path / "A.fmu")])
    assert first == (
        "nnpid-cosim build-fmu: BuildError: no C compiler found (tried the cc argument, $CC, "
        "gcc, cc); install gcc"
    )
    assert not (tmp_path / "A.fmu").exists()
    with pytest.raises(build.BuildError):
        main(["--debug", "build-fmu", "--out", str(tmp_path / "A.fmu")])


def test_the_console_script_exit_statuses(tmp_path):
    diagram = tmp_path / "ok.toml"
    diagram.write_text(NAN_DIAGRAM.replace("1.0e200", "0.5"))
    cases = [
        (["analyze", "--bogus"], 2),
        (["simulate", str(tmp_path / "missing.toml")], 2),
        (["simulate", str(diagram)], 0),
    ]
    for argv, status in cases:
        done = subprocess.run([*CLI, *argv], capture_output=True, text=True, timeout=60)
        assert done.returncode == status, (argv, done.stderr)
        assert "Traceback" not in done.stderr
        if status:
            assert 1 <= len(done.stderr.strip().splitlines()) <= 2


# --------------------------------------------------------------------------- Ctrl-C


def _metrics_runs(out: Path) -> dict[tuple[str, str], list[dict]]:
    runs: dict[tuple[str, str], list[dict]] = {}
    with open(out / "metrics.csv", newline="") as handle:
        for row in csv.DictReader(handle):
            runs.setdefault((row["controller"], row["seed"]), []).append(row)
    return runs


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs POSIX signals")
def test_an_interrupted_reproduce_keeps_finished_runs_and_resume_skips_them(tmp_path):
    out = tmp_path / "results"
    exe = shutil.which("nnpid-cosim", path=os.path.dirname(sys.executable))
    base = [exe] if exe else CLI
    # the normal mode runs one run per task, so runs finish one by one (the accelerated
    # campaign finishes a structure's runs as one batch, and Ctrl-C lets that batch end)
    argv = [*base, "reproduce", "--scenarios", "no-load", "--controllers", "pid,nnpid-ac",
            "--quick", "--seeds", "5", "--no-limit", "--out", str(out),
            "--mode", "normal"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    metrics = out / "metrics.csv"
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if metrics.exists() and len(metrics.read_text().splitlines()) >= 1 + 2 * 4:
                break  # two runs finished
            time.sleep(0.02)
        assert proc.poll() is None, "the campaign ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted: finishing the run(s) in progress" in stderr
    assert "interrupted: finished runs are kept; rerun with --resume" in stderr
    assert "Traceback" not in stderr
    runs = _metrics_runs(out)
    traces = sorted(p.name for p in (out / "traces").iterdir())
    assert 2 <= len(runs) < 6  # the pid runs once (seed-independent), nnpid-ac on 5 seeds
    # every finished run is complete: four metrics rows and a whole trace, nothing else
    assert traces == sorted(f"no-load_{c}_seed{s}.csv" for c, s in runs)
    for (controller, seed), rows in runs.items():
        assert len(rows) == 4
        trace = np.loadtxt(out / "traces" / f"no-load_{controller}_seed{seed}.csv",
                           delimiter=",", skiprows=1)  # fmt: skip
        assert trace.shape == (3001, 13) and trace[-1, 0] == pytest.approx(3.0)
    info = json.loads((out / "run.json").read_text())
    assert info["interrupted"] is True and len(info["runs"]) == len(runs)
    before = _metrics_runs(out)

    status = main(["reproduce", "--scenarios", "no-load", "--controllers", "pid,nnpid-ac",
                   "--quick", "--seeds", "5", "--no-limit", "--out", str(out), "--resume",
                   "--jobs", "1", "--mode", "normal"])  # fmt: skip
    assert status == 0
    info = json.loads((out / "run.json").read_text())
    assert info["skipped_on_resume"] == len(before) and not info["interrupted"]
    redone = {(r["controller"], str(r["seed"])) for r in info["runs"]}
    assert redone.isdisjoint(before) and len(redone) + len(before) == 6
    after = _metrics_runs(out)
    assert len(after) == 6
    for key, rows in before.items():
        assert after[key] == rows  # the finished runs were kept as they were
