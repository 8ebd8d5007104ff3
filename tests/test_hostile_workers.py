"""A pool worker that dies: its own error is shown and recorded, the campaign goes on.

The crash is real: a copy of the session's ``RobotArm4.fmu`` whose shared library is a
sound ELF library (it passes every check before loading) that raises SIGBUS as it is
loaded, as a library mapped past the end of its file does.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile

import pytest

from nnpid_cosim.experiments.sweep import run_campaign
from nnpid_cosim.experiments.sweep.expand import make_config

BINARY = "binaries/linux64/RobotArm4.so"
CRASH_C = """
#include <signal.h>
__attribute__((constructor)) static void crash_on_load(void) { raise(SIGBUS); }
int fmi2GetVersion(void) { return 0; }
"""


@pytest.fixture
def crashing_fmu(robot_arm_fmu, tmp_path):
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("a C compiler is needed to build the crashing library")
    source, library = tmp_path / "crash.c", tmp_path / "crash.so"
    source.write_text(CRASH_C)
    subprocess.run([gcc, "-shared", "-fPIC", str(source), "-o", str(library)], check=True)
    out = tmp_path / "Crash.fmu"
    with zipfile.ZipFile(robot_arm_fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = library.read_bytes() if info.filename == BINARY else src.read(info)
            dst.writestr(info, data)
    return out


def test_a_dying_worker_shows_its_own_error_and_the_campaign_goes_on(crashing_fmu, tmp_path):
    crash = make_config("no-load", "pid", 100, plant="fmu", fmu_path=crashing_fmu, t_end=0.05)
    fine = [make_config("no-load", "pid", 100, t_end=0.05),
            make_config("no-load", "pid", 100, t_end=0.06)]  # fmt: skip
    result = run_campaign([crash, *fine], tmp_path / "out", jobs=2, progress=False)
    by_id = {r.config.run_id: r for r in result.results}
    assert [by_id[c.run_id].status for c in fine] == ["ok", "ok"]  # the campaign went on
    failed = by_id[crash.run_id]
    assert failed.status == "failed"
    assert failed.error.startswith("the worker process ")
    # how the process ended is the OS's word (killed by SIGBUS, or an exit status when the
    # interpreter's fault handler ends it first, as seen under load); its own error is the point
    assert " died in this run (it " in failed.error
    assert "): Fatal Python error: Bus error" in failed.error
    assert "innermost Python frame: File " in failed.error  # where it was: the dlopen
    (record,) = json.loads((tmp_path / "out" / "failures.json").read_text())
    assert record["run_id"] == crash.run_id and "Fatal Python error: Bus error" in record["error"]
    assert len(result.results) == 3  # each run once: the crash was not retried 3 times
