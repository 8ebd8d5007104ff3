"""Outputs that are never lost: every CLI write is atomic, an output over an input is refused,
a run's own error survives a failed write, the campaign folder lock covers the outputs.

A full disk is played by a writer that writes half a file and raises ``OSError(ENOSPC)``; a
read-only or missing folder by an ``--out`` whose folder does not exist (the tests may run
as root, for whom permissions do not stop a write).
"""

from __future__ import annotations

import errno
import json

import pytest

from nnpid_cosim.cli import main

NAN_DIAGRAM = """connections = ["z.y -> c.u", "c.y -> g.u"]
[run]
step = 0.1
t_end = 1.0
[blocks.z]
type = "Constant"
[blocks.c]
type = "LinearPlant"
A = [[GROWTH]]
B = [[0.0]]
C = [[1.0]]
dt = 0.1
x0 = [1.0]
[blocks.g]
type = "Gain"
"""


def _diagram(tmp_path, growth: str = "0.5"):
    path = tmp_path / "v.toml"
    path.write_text(NAN_DIAGRAM.replace("GROWTH", growth))
    return path


def _err(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.strip()]


def test_an_output_over_the_input_is_refused_and_the_input_kept(capsys, tmp_path):
    diagram = _diagram(tmp_path)
    text = diagram.read_text()
    assert main(["simulate", str(diagram), "--out", str(diagram)]) == 2
    (line,) = _err(capsys)
    assert line == (
        f"nnpid-cosim simulate: error: --out {diagram} is the diagram file, which this command "
        "reads; refusing to overwrite it (write the output to another file)"
    )
    roundabout = tmp_path / ".." / tmp_path.name / "v.toml"  # the same file by another name
    assert main(["simulate", str(diagram), "--plot", str(roundabout)]) == 2
    assert _err(capsys)[0].startswith(f"nnpid-cosim simulate: error: --plot {roundabout} is the ")
    csv = tmp_path / "run.csv"
    assert main(["simulate", str(diagram), "--out", str(csv), "--plot", str(csv)]) == 2
    assert _err(capsys) == [
        f"nnpid-cosim simulate: error: --out and --plot are the same file ({csv}); give two"
    ]
    assert diagram.read_text() == text and not csv.exists()


class _HalfThenFullDisk:
    """A csv.writer that writes the header and part of a row, then finds the disk full."""

    def __init__(self, fh, *args, **kwargs):
        self.fh, self.rows = fh, 0

    def writerow(self, row):
        self.rows += 1
        if self.rows > 2:
            self.fh.write("0.1,")
            raise OSError(errno.ENOSPC, "No space left on device")
        self.fh.write(",".join(str(v) for v in row) + "\n")


def test_a_full_disk_keeps_the_previous_csv_whole(capsys, tmp_path, monkeypatch):
    diagram, csv = _diagram(tmp_path), tmp_path / "run.csv"
    assert main(["simulate", str(diagram), "--out", str(csv)]) == 0
    before = csv.read_text()
    monkeypatch.setattr("nnpid_cosim.diagram.result.csv.writer", _HalfThenFullDisk)
    capsys.readouterr()
    assert main(["simulate", str(diagram), "--out", str(csv)]) == 1
    assert _err(capsys)[0].startswith("nnpid-cosim simulate: OSError: [Errno 28] No space left")
    assert csv.read_text() == before  # the previous CSV, whole
    # no partial file; run.json is the first run's sidecar, also as it was
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json", "v.toml"]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_failed_write_keeps_the_runs_own_error(capsys, tmp_path, monkeypatch):
    diagram = _diagram(tmp_path, "1.0e200")  # overflows to inf at t = 0.2 s
    missing = tmp_path / "no-such-folder" / "run.csv"
    assert main(["simulate", str(diagram), "--out", str(missing)]) == 1
    first, second = _err(capsys)
    assert first.startswith("nnpid-cosim simulate: NonFiniteSignalError: non-finite value [inf]")
    assert second.startswith(f"the samples could not be written to {missing} (")
    assert "the error record could not be written (" in second
    # the CSV cannot be written (a full disk) but the record can: it holds the run's error
    monkeypatch.setattr("nnpid_cosim.diagram.result.csv.writer", _HalfThenFullDisk)
    csv = tmp_path / "run.csv"
    assert main(["simulate", str(diagram), "--out", str(csv)]) == 1
    first, second = _err(capsys)
    assert first.startswith("nnpid-cosim simulate: NonFiniteSignalError")
    record = json.loads((tmp_path / "run.error.json").read_text())
    assert record["error"] == "NonFiniteSignalError" and record["block"] == "g"
    assert record["write_errors"][0].startswith(f"the samples could not be written to {csv}")
    assert not csv.exists()


@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_simulate_writes_are_atomic_names(tmp_path, option, monkeypatch):
    """The final name appears only by a rename of a complete file."""
    import os

    renamed = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (renamed.append((str(a), str(b))), real(a, b)))
    target = tmp_path / ("run.csv" if option == "--out" else "run.png")
    assert main(["simulate", str(_diagram(tmp_path)), option, str(target)]) == 0
    assert any(b == str(target) and ".partial" in a for a, b in renamed)
