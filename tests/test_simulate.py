"""``nnpid-cosim simulate``: one CSV convention (time, block.port[i], SI units) and --plot in
diagram mode and in scenario mode."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from nnpid_cosim.cli import main
from nnpid_cosim.diagram import SimulationResult
from nnpid_cosim.experiments.scenarios import run_scenario

EXAMPLES = Path(__file__).parents[1] / "examples"


def _read(path: Path) -> tuple[list[str], np.ndarray]:
    """The column names (the headers without their units) and the values."""
    from nnpid_cosim.signal_table import split_header

    with path.open(newline="") as handle:
        header = [split_header(cell)[0] for cell in next(csv.reader(handle))]
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _joints(name: str) -> list[str]:
    return [f"{name}[{j}]" for j in range(1, 5)]


def test_scenario_mode_writes_the_diagram_convention_in_si_units_and_plots(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    argv = ["simulate", "--scenario", "max-load", "--controller", "pid", "--t-end", "0.05",
            "--out", str(out), "--plot", str(png)]  # fmt: skip
    assert main(argv) == 0
    header, table = _read(out)
    # controller.kp: the logged gain behind negative_kp_time_s (docs/evaluation.md)
    assert header == ["time", *_joints("reference.y"), *_joints("plant.q"),
                      *_joints("controller.u"), *_joints("disturbance.y"),
                      *_joints("controller.kp")]  # fmt: skip
    run = run_scenario("max-load", "pid", t_end=0.05)
    np.testing.assert_array_equal(table[:, 0], run.time)
    np.testing.assert_array_equal(table[:, 5:9], run.q)  # radians, every digit
    assert table[0, 6] == -math.pi / 2  # joint 2 hangs at -90 deg, written in rad
    np.testing.assert_array_equal(table[:, 9:13], run.u)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    first = out.read_text().splitlines()[0].split(",")
    assert first[:2] == ["time [s]", "reference.y[1] [rad]"] and "controller.u[4] [V]" in first
    again = SimulationResult.from_csv(out)  # the project's own reader takes the units back
    assert again.units["plant.q"] == "rad" and np.array_equal(again["plant.q"], run.q)
    printed = capsys.readouterr().out
    assert "plant.q = [" in printed and "] rad" in printed  # the units beside the values


def test_diagram_mode_uses_the_same_convention(tmp_path):
    out, png = tmp_path / "arm.csv", tmp_path / "arm.png"
    assert main(["simulate", str(EXAMPLES / "arm_pid.toml"), "--t-end", "0.05", "--out",
                 str(out), "--plot", str(png)]) == 0  # fmt: skip
    header, table = _read(out)
    assert header[0] == "time" and set(_joints("arm.q")) <= set(header)
    q2 = table[0, header.index("arm.q[2]")]
    assert q2 == -math.pi / 2  # rad, as in scenario mode
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
