"""Locks that name their holder and outlive no process: ``tune --resume`` on a study another
process tunes, a lock file left by a killed process, a campaign folder held through the
outputs.

The other process is a real one (``python -c``) that takes the lock, says so on stdout and
holds it until its stdin closes.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.experiments.lockfile import LockHeldError, held
from nnpid_cosim.experiments.tuning.lock import StudyLockedError, study_lock

_HOLDER = """
import sys
from pathlib import Path
from nnpid_cosim.experiments.lockfile import held
with held(Path(sys.argv[1]), "x"):
    print("held", flush=True)
    sys.stdin.read()
"""


def _hold(lock_file: Path) -> subprocess.Popen:
    """A live process holding ``lock_file`` (close its stdin to end it)."""
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(lock_file)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "held"
    return proc


def _release(proc: subprocess.Popen) -> None:
    proc.stdin.close()
    proc.wait(timeout=30)


def test_tune_resume_on_a_study_another_process_holds_is_refused_naming_it(capsys, tmp_path):
    (tmp_path / "pid-search").mkdir()
    (tmp_path / "pid-search" / "study.sqlite3").write_bytes(b"")  # the study to resume
    proc = _hold(tmp_path / "pid-search" / ".tune.lock")
    try:
        status = main(["tune", "--controller", "pid-search", "--budget", "1", "--resume", "--out",
                       str(tmp_path)])  # fmt: skip
    finally:
        _release(proc)
    assert status == 2
    err = capsys.readouterr().err.strip()
    study = tmp_path / "pid-search" / "study.sqlite3"
    assert err.startswith(
        f"nnpid-cosim tune: error: the study {study} is in use by process {proc.pid} (nnpid-cosim "
    ), err
    assert "wait for it to finish, or stop it" in err
    assert (tmp_path / "pid-search" / "study.sqlite3").read_bytes() == b""  # untouched


def test_a_lock_left_by_a_dead_process_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)
    lock = tmp_path / "pid" / ".tune.lock"
    lock.parent.mkdir()
    lock.write_text(json.dumps({"pid": pid, "command": "nnpid-cosim tune --resume"}))
    with study_lock(tmp_path, "pid") as info:
        assert info.stale["pid"] == pid  # whose lock was taken over
        assert json.loads(lock.read_text())["pid"] != pid  # the new holder is this process
        with study_lock(tmp_path, "pid") as again:  # re-entrant in one process
            assert again.stale is None
    assert lock.read_text() == ""  # released: no holder recorded
    proc = _hold(lock)
    try:
        with pytest.raises(StudyLockedError, match=rf"is in use by process {proc.pid} \("):
            with study_lock(tmp_path, "pid"):
                pass
    finally:
        _release(proc)
    with held(lock, "the study") as info:  # the holder exited: free again, not stale
        assert info.stale is None


def test_a_campaign_folder_lock_names_the_process(tmp_path):
    from nnpid_cosim.experiments.sweep import SweepError
    from nnpid_cosim.experiments.sweep.campaign import folder_lock

    proc = _hold(tmp_path / ".sweep.lock")
    try:
        with pytest.raises(SweepError, match=rf"in use by process {proc.pid} .*another sweep"):
            with folder_lock(tmp_path):
                pass
        with pytest.raises(LockHeldError):
            with held(tmp_path / ".sweep.lock", "x"):
                pass
    finally:
        _release(proc)


def _locked_elsewhere(lock_file: Path) -> bool:
    """Whether an flock on ``lock_file`` through a new open file is refused (held)."""
    import fcntl

    with open(lock_file, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh, fcntl.LOCK_UN)
        return False


def test_reproduce_holds_its_folder_lock_until_the_last_output(tmp_path, monkeypatch):
    """The runs (run_campaign) and the outputs (write_outputs, run.json) are replaced by
    probes of the lock: both happen while it is held, and it is free afterwards."""
    from types import SimpleNamespace

    import nnpid_cosim.experiments.report as report
    import nnpid_cosim.experiments.sweep as sweep
    from nnpid_cosim.commands.reproduce import reproduce

    lock, seen = tmp_path / ".sweep.lock", []

    def campaign(configs, out, **kwargs):
        seen.append(("runs", _locked_elsewhere(lock)))
        return SimpleNamespace(interrupted=False, failures=[], results=[], skipped=0)

    def outputs(out, **kwargs):
        seen.append(("outputs", _locked_elsewhere(lock)))
        return {}

    monkeypatch.setattr(sweep, "run_campaign", campaign)
    monkeypatch.setattr(report, "write_outputs", outputs)
    info, status = reproduce(
        tmp_path, seeds=[100], t_end=0.05, jobs=1, scenarios=["no-load"], controllers=["pid"],
        physical_limit=False, progress=False,
    )  # fmt: skip
    assert status == 0 and seen == [("runs", True), ("outputs", True)]
    assert (tmp_path / "run.json").exists() and not _locked_elsewhere(lock)
    assert lock.read_text() == ""  # no holder recorded after the session
