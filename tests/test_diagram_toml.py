"""Saving a diagram built in Python: Diagram.to_toml writes a file that loads back to the same
diagram and the same run, bit for bit; an unwritable block is named."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    MeasurementNoise,
    Port,
    Pulse,
    Saturation,
    SensorDropout,
    Step,
    StuckActuator,
    Sum,
    TorquePulse,
    UnitDelay,
)
from nnpid_cosim.diagram import Diagram, Subsystem
from nnpid_cosim.files.block_registry import BlockRegistry
from nnpid_cosim.files.diagram_file import load_diagram
from nnpid_cosim.files.diagram_toml import DiagramSaveError, diagram_to_toml


def python_diagram() -> Diagram:
    """A loop over most of the library: a controller of the registry with an override, the
    nonlinear arm with its parameters, noise, faults and a subsystem."""
    import control

    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers import make_controller
    from nnpid_cosim.plants import ArmParameters

    sensor = Diagram()
    sensor.add("noise", MeasurementNoise(1e-4, 7, width=4))
    sensor.add("drop", SensorDropout(0.02, 0.01, width=4, channels=[2]))
    sensor.connect("noise.y", "drop.u")
    d = Diagram()
    d.add("ref", Step(0.01, initial=[0.0] * 4, final=[0.7, -0.5, 1.0, 0.5], unit="rad"))
    d.add("ctl", make_controller("nnpid-ac", seed=101, kappa=7.5))
    d.add("stuck", StuckActuator(0.03, float("inf"), value=-5.0, width=4, channels=[4]))
    d.add("arm", ArmPlantBlock(parameters=ArmParameters(payload=1.5, gear_ratio=90.0)))
    d.add("tau", TorquePulse(amplitude=[-1.0, 0.0, 1.0, 2.0], start=0.02, duration=0.005))
    d.add("sensor", Subsystem(sensor, inputs={"q": "noise.u"}, outputs={"q": "drop.y"}))
    d.add("lag", LinearPlant(control.tf([2.0], [0.05, 1.0]), input_unit="rad", output_unit="rad"))
    d.add("err", Sum("+-", width=1))
    d.add("pick", Gain([[1.0, 0.0, 0.0, 0.0]]))
    d.add("pulse", Pulse(0.1, 0.0, 0.01, period=0.02, unit="rad"))
    d.add("sat", Saturation(-0.5, 0.5))
    d.add("z", UnitDelay(sample_period=2e-3))
    d.add("dummy", Constant(1.0))
    d.connect("ref.y", "ctl.r")
    d.connect("sensor.q", "ctl.y")
    d.connect("ctl.u", "stuck.u")
    d.connect("stuck.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    d.connect("arm.q", "sensor.q", "pick.u")
    d.connect("pick.y", "err.u1")
    d.connect("pulse.y", "err.u2")
    d.connect("err.y", "sat.u")
    d.connect("sat.y", "lag.u")
    d.connect("lag.y", "z.u")
    return d


def test_a_python_diagram_saved_and_loaded_is_the_same_diagram_and_run(tmp_path):
    pytest.importorskip("nnpid_cosim.plants")
    original = python_diagram()
    path = original.to_toml(tmp_path / "d.toml", t_end=0.05, description="saved")
    loaded = load_diagram(path)
    # the same diagram: one block per name, same classes, same ports, same wires
    assert list(loaded.diagram.blocks) == list(original.blocks)
    for name, block in original.blocks.items():
        other = loaded.diagram.blocks[name]
        assert type(other) is type(block), name
        assert other.input_ports == block.input_ports and other.output_ports == block.output_ports
    assert loaded.diagram.connections == original.connections
    assert loaded.diagram.blocks["ctl"].kappa == 7.5
    assert loaded.diagram.blocks["arm"].params.gear_ratio == 90.0
    # writing the loaded one gives the same text (nothing lost or added on the way)
    assert diagram_to_toml(loaded.diagram, t_end=0.05, description="saved") == path.read_text()
    # the same run, bit for bit
    a, b = original.run(0.05), loaded.run()
    assert a.signals == b.signals
    for s in a.signals:
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)
    assert np.ptp(a["arm.q"][:, 0]) > 1e-3  # the arm moved


def test_a_controller_built_from_its_class_reloads_with_its_own_settings(tmp_path):
    pytest.importorskip("nnpid_cosim.plants")
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers import NNPIDAC, controller_settings

    d = Diagram()
    d.add("ref", Constant([0.7, -0.5, 1.0, 0.5], unit="rad"))
    d.add("ctl", NNPIDAC(seed=3))  # the class defaults, not the registered settings
    d.add("arm", ArmPlantBlock())
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    loaded = load_diagram(d.to_toml(tmp_path / "d.toml", t_end=0.05))
    original, reloaded = d.blocks["ctl"], loaded.diagram.blocks["ctl"]
    registered = controller_settings("nnpid-ac")
    differ = {k for k, v in registered.items() if getattr(original, k) != v}
    # the registered settings that the tuner chose differ from the class defaults: the
    # searched ones and the setting's fixed projection
    from nnpid_cosim.experiments.tuning.spaces import get_space

    space = get_space("nnpid-ac")
    searched = {p.name for p in space.parameters} | set(space.fixed)
    assert "kd_projection" in differ and differ <= searched and len(differ) >= 4
    for k in registered:
        assert getattr(reloaded, k) == getattr(original, k), k
    a, b = d.run(0.05), loaded.run()
    assert a.signals == b.signals
    for s in a.signals:
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)


class Doubler(Block):
    """A user's block, not registered."""

    direct_feedthrough = True

    def __init__(self, width: int = 1) -> None:
        self.input_ports = {"u": Port(width)}
        self.output_ports = {"y": Port(width)}

    def outputs(self, t, inputs):
        return {"y": 2.0 * inputs["u"]}


def test_a_block_that_cannot_be_written_is_named_and_registering_it_fixes_it(tmp_path):
    d = Diagram()
    d.add("src", Constant([1.0, 2.0]))
    d.add("twice", Doubler(width=2))
    d.add("obj", Gain(1.0))
    d.connect("src.y", "twice.u")
    d.connect("twice.y", "obj.u")
    with pytest.raises(DiagramSaveError) as info:
        d.to_toml(tmp_path / "d.toml")
    assert str(info.value) == (
        "block 'twice' (Doubler) cannot be written: its class Doubler is not registered; "
        'register it with nnpid_cosim.files.diagram_file.register_block("Doubler", Doubler) (its '
        "keyword parameters become the file's keys)"
    )
    registry = BlockRegistry()
    for cls in (Constant, Gain, Doubler):
        registry.register(cls.__name__, cls)
    text = diagram_to_toml(d, t_end=0.01, registry=registry)
    assert '[blocks.twice]\ntype = "Doubler"\nwidth = 2\n' in text
    loaded = load_diagram(_write(tmp_path / "ok.toml", text), registry=registry)
    np.testing.assert_array_equal(loaded.run()["obj.y"][-1], [2.0, 4.0])


def _write(path, text):
    path.write_text(text)
    return path
