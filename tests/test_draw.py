"""Pictures of diagrams: what the drawing shows, the command, and the missing-dot error."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.diagram.draw import DrawError
from nnpid_cosim.files.diagram_file import load_diagram

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot not installed")


def svg_texts(path: Path) -> list[str]:
    root = ET.parse(path).getroot()
    return [t.text for t in root.iter("{http://www.w3.org/2000/svg}text") if t.text]


@needs_dot
def test_the_arm_example_shows_blocks_types_ports_and_labelled_wires(tmp_path):
    loaded = load_diagram(EXAMPLES / "arm_pid.toml")
    texts = svg_texts(loaded.diagram.draw(tmp_path / "arm.svg", title="arm"))
    for name in ("reference", "Constant", "ctl", "arm", "ArmPlantBlock", "dist", "TorquePulse"):
        assert name in texts
    for port in ("r", "y", "u", "q", "qd", "i", "tau_d"):
        assert port in texts
    # wires: width and unit, the unit the check infers for every output
    assert texts.count("[4] rad") == 2 and "[4] V" in texts and "[4] N m" in texts
    assert "logged: tau_m" in texts


@needs_dot
def test_subsystems_are_framed_boxes_and_wires_name_the_ports_they_pass(tmp_path):
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from test_subsystem import nested_loop

    path = nested_loop().draw(tmp_path / "nested.svg")
    root = ET.parse(path).getroot()
    clusters = [
        g for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("class") == "cluster"
    ]
    assert len(clusters) == 2
    texts = svg_texts(path)
    assert "ctl (Subsystem)" in texts and "stage (Subsystem)" in texts
    assert "ctl.stage.u > ctl.u" in texts and "ctl.r" in texts


@needs_dot
def test_the_draw_command_writes_svg_and_png(tmp_path, capsys):
    out = tmp_path / "d.svg"
    assert main(["draw", str(EXAMPLES / "linear_closed_loop.toml"), "--out", str(out)]) == 0
    assert "written:" in capsys.readouterr().out and "joint" in svg_texts(out)
    png = tmp_path / "d.png"
    assert main(["draw", str(EXAMPLES / "linear_closed_loop.toml"), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_dot_the_error_says_how_to_install_it_and_dot_text_still_works(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    diagram = load_diagram(EXAMPLES / "linear_closed_loop.toml").diagram
    with pytest.raises(DrawError, match="needs Graphviz's 'dot' program, which is not on PATH: "
                       r"install Graphviz \(Debian/Ubuntu: apt-get install graphviz"):  # fmt: skip
        diagram.draw(tmp_path / "d.svg")
    text = diagram.draw(tmp_path / "d.dot").read_text()
    assert text.startswith("digraph diagram {") and "joint:o0:e" in text
    assert main(["draw", str(EXAMPLES / "linear_closed_loop.toml"), "--out",
                 str(tmp_path / "d.png")]) == 2  # fmt: skip
    assert "apt-get install graphviz" in capsys.readouterr().err
    with pytest.raises(DrawError, match=r"the suffix must be one of \.svg, \.png, \.pdf"):
        diagram.draw(tmp_path / "d.jpg")
