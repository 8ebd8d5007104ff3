"""Scopes and plants: a Recorder runs in accelerated mode (the same samples as the normal
mode); LinearPlant keeps python-control's named input and output groups as ports."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from nnpid_cosim.blocks import Recorder, Sine
from nnpid_cosim.diagram import Diagram


def _scope(period: float | None) -> Diagram:
    d = Diagram()
    d.add("s", Sine([1.0, 2.0], 3.0))
    d.add("rec", Recorder({"q": 2}, sample_period=period))
    d.connect("s.y", "rec.q")
    return d


@pytest.mark.parametrize("period", [None, 0.01])
def test_a_recorder_runs_accelerated_and_keeps_the_same_samples(period):
    if shutil.which("gcc") is None:
        pytest.skip("the accelerated mode needs a C compiler")
    normal, fast = _scope(period), _scope(period)
    normal.run(0.05)
    fast.run(0.05, mode="accelerated")
    a, b = normal.blocks["rec"], fast.blocks["rec"]
    assert len(a.time) == (51 if period is None else 6)
    assert np.array_equal(a.time, b.time) and np.array_equal(a["q"], b["q"])


def _grouped_plant():
    control = pytest.importorskip("control")
    from nnpid_cosim.blocks import LinearPlant

    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 0.0]])
    C, D = np.eye(2), np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0]])
    sys = control.ss(A, B, C, D, inputs=["u[1]", "u[2]", "tau_d[1]"], outputs=["q[1]", "q[2]"])
    return sys, LinearPlant(sys, units={"u": "V", "tau_d": "N m", "q": "rad"})


def _driven(plant) -> Diagram:
    from nnpid_cosim.blocks import Constant

    d = Diagram()
    d.add("p", plant)
    d.add("u", Constant([1.0, 2.0], unit="V"))
    d.add("t", Constant(0.5, unit="N m"))
    d.connect("u.y", "p.u")
    d.connect("t.y", "p.tau_d")
    return d


def test_linear_plant_keeps_named_groups_as_ports_with_units(tmp_path):
    from nnpid_cosim.blocks import Constant, LinearPlant
    from nnpid_cosim.files.diagram_file import load_diagram

    sys, plant = _grouped_plant()
    assert {k: (p.width, p.unit) for k, p in plant.input_ports.items()} == {
        "u": (2, "V"), "tau_d": (1, "N m")}  # fmt: skip
    assert {k: (p.width, p.unit) for k, p in plant.output_ports.items()} == {
        "q": (2, "rad"), "x": (2, "1")}  # fmt: skip
    grouped = _driven(plant).run(0.02)
    single = Diagram()  # the same system with python-control's default names: one port u
    import control

    single.add("p", LinearPlant(control.ss(sys.A, sys.B, sys.C, sys.D)))
    single.add("u", Constant([1.0, 2.0, 0.5]))
    single.connect("u.y", "p.u")
    assert list(single.blocks["p"].input_ports) == ["u"]
    assert np.array_equal(grouped["p.q"], single.run(0.02)["p.y"])
    _driven(plant).to_toml(tmp_path / "g.toml", t_end=0.02)
    again = load_diagram(tmp_path / "g.toml").run()
    assert np.array_equal(again["p.q"], grouped["p.q"]) and again.units["p.q"] == "rad"
    lin = _driven(_grouped_plant()[1]).linearize(["p.tau_d"], ["p.q"])
    assert lin.jacobians["p"] == "exact" and lin.ninputs == 1 and lin.noutputs == 2
    if shutil.which("gcc") is not None:
        fast = _driven(_grouped_plant()[1]).run(0.02, mode="accelerated")
        np.testing.assert_allclose(fast["p.q"], grouped["p.q"], rtol=0, atol=1e-15)
