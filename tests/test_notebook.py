"""The example notebook runs as written (executed with nbclient), and the objects it shows
display themselves: a diagram as SVG (or its text without Graphviz), a result as HTML."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain
from nnpid_cosim.diagram import Diagram

NOTEBOOK = Path(__file__).parents[1] / "examples" / "arm_pid.ipynb"


def test_the_example_notebook_runs(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()  # fmt: skip
    outputs = {i: c.outputs for i, c in enumerate(nb.cells) if c.cell_type == "code"}
    assert "Diagram(step=0.001" in outputs[1][0]["data"]["text/plain"]
    html = outputs[2][0]["data"]["text/html"]
    assert "1001 samples, t = 0 .. 1 s" in html and "seeds: ctl: 100" in html
    printed = outputs[3][0]["text"]
    angles = [float(v) for v in printed.strip(" []\n").split()]
    assert angles == pytest.approx([45.0, -30.0, 60.0, 30.0], abs=2.0)
    assert any("image/png" in o.get("data", {}) for o in outputs[3])
    assert (tmp_path / "run.csv").read_text().startswith("time [s],arm.q[1] [rad]")


def _small() -> Diagram:
    d = Diagram()
    d.add("c", Constant([1.0, 2.0], unit="rad"))
    d.add("g", Gain(2.0))
    d.connect("c.y", "g.u")
    return d


def test_displays_and_plot_in_degrees():
    d = _small()
    text = repr(d)
    assert "c: Constant(in: -; out: y[2])" in text and "c.y -> g.u" in text
    svg = d._repr_svg_()
    assert (svg is None) == (shutil.which("dot") is None)
    if svg is not None:  # laid out by dot: the blocks' names and types are in the picture
        assert "<svg" in svg and "Constant" in svg and "Gain" in svg
    r = d.run(0.002)
    html = r._repr_html_()
    assert "<td>g.y</td><td>2</td><td>rad</td>" in html and "seeds: none" in html
    values, unit = r.converted("g.y", "deg")
    assert unit == "deg" and np.allclose(values[-1], np.degrees([2.0, 4.0]), rtol=1e-15)
    with pytest.raises(ValueError, match=r"cannot show 'g.y' in 'V': it is in 'rad'"):
        r.converted("g.y", "V")
    import matplotlib

    matplotlib.use("Agg")
    fig = r.plot(["g.y"], unit="deg")
    assert fig.axes[0].get_ylabel() == "g.y\n[deg]"
    assert np.allclose(fig.axes[0].lines[0].get_ydata()[-1], np.degrees(2.0))


def test_the_drawing_lists_a_controllers_logged_signals():
    from nnpid_cosim.blocks import Controller

    d = Diagram()
    d.add("r", Constant([0.0] * 4, unit="rad"))
    d.add("ctl", Controller("nnpid-ac"))
    d.connect("r.y", "ctl.r")
    d.connect("r.y", "ctl.y")
    assert "logged: kp, ki, kd" in d.to_dot()
