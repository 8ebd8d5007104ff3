"""Subsystems: nesting, the checks seeing through them, and the diagram-file forms."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain, LinearPlant, Saturation, Step, Sum, UnitDelay
from nnpid_cosim.diagram import Diagram, DiagramError, DivergenceError, Subsystem
from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram, loads_diagram

H = 1e-3


def _plant():
    return LinearPlant.from_data(num=[0.5269], den=[0.001573, 1.0, 0.0], input_unit="V",
                                 output_unit="rad")  # fmt: skip


def flat_loop() -> Diagram:
    d = Diagram(step=H)
    d.add("ref", Step(0.01, final=0.5, unit="rad"))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(20.0, input_unit="rad", output_unit="V"))
    d.add("sat", Saturation(-5.0, 5.0))
    d.add("plant", _plant())
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "sat.u")
    d.connect("sat.y", "plant.u")
    return d


def nested_loop() -> Diagram:
    """The flat loop with the controller in a subsystem whose gain stage is a subsystem."""
    stage = Diagram()
    stage.add("kp", Gain(20.0, input_unit="rad", output_unit="V"))
    stage.add("sat", Saturation(-5.0, 5.0))
    stage.connect("kp.y", "sat.u")
    ctl = Diagram()
    ctl.add("err", Sum("+-"))
    ctl.add("stage", Subsystem(stage, inputs={"e": "kp.u"}, outputs={"u": "sat.y"}))
    ctl.connect("err.y", "stage.e")
    d = Diagram(step=H)
    d.add("ref", Step(0.01, final=0.5, unit="rad"))
    d.add("ctl", Subsystem(ctl, inputs={"r": "err.u1", "y": "err.u2"}, outputs={"u": "stage.u"}))
    d.add("plant", _plant())
    d.connect("ref.y", "ctl.r")
    d.connect("plant.y", "ctl.y")
    d.connect("ctl.u", "plant.u")
    return d


def test_a_nested_loop_equals_the_flat_one_bit_for_bit():
    flat = flat_loop().run(0.3)
    nested = nested_loop().run(0.3)
    np.testing.assert_array_equal(nested["plant.y"], flat["plant.y"])
    np.testing.assert_array_equal(nested["ctl.stage.sat.y"], flat["sat.y"])
    assert nested.units["ctl.stage.sat.y"] == "V" and nested.units["ctl.err.y"] == "rad"
    assert nested_loop().order() == ["ref", "plant", "ctl.err", "ctl.stage.kp", "ctl.stage.sat"]
    assert flat["plant.y"][-1] == pytest.approx(0.5, abs=0.05)  # and it is a working loop


def _watched_loop(limit: float) -> Diagram:
    """The flat loop, watched: its plant's output may not pass ``limit`` (rad)."""

    def check(block):
        y = float(block.outputs(0.0, None)["y"][0])
        return f"y = {y:.9g} rad passed {limit} rad" if y > limit else None

    d = flat_loop()
    d.watch("plant", check)
    return d


def test_a_watch_inside_a_subsystem_fires_at_the_same_sample_as_in_the_inner_diagram():
    with pytest.raises(DivergenceError) as alone:
        _watched_loop(0.25).run(0.3)  # the step response passes 0.25 rad on its way to 0.5
    outer = Diagram(step=H)
    outer.add("loop", Subsystem(_watched_loop(0.25), outputs={"y": "plant.y"}))
    with pytest.raises(DivergenceError) as nested:
        outer.run(0.3)
    assert 0.01 < alone.value.time < 0.29
    assert nested.value.time == alone.value.time
    assert nested.value.check == alone.value.check
    assert "'loop.plant'" in str(nested.value)
    np.testing.assert_array_equal(
        nested.value.result["loop.plant.y"], alone.value.result["plant.y"]
    )


def test_a_loop_through_a_subsystem_is_found():
    inner = Diagram()
    inner.add("g", Gain(2.0))
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("sum", Sum("+-"))
    d.add("sub", Subsystem(inner, inputs={"u": "g.u"}, outputs={"y": "g.y"}))
    d.connect("src.y", "sum.u1")
    d.connect("sum.y", "sub.u")
    d.connect("sub.y", "sum.u2")
    with pytest.raises(DiagramError) as info:
        d.check()
    assert info.value.problems[0].startswith("algebraic loop through blocks 'sum' -> 'sub.g' -> ")
    # a UnitDelay inside breaks it
    inner2 = Diagram()
    inner2.add("g", Gain(2.0))
    inner2.add("z", UnitDelay())
    inner2.connect("g.y", "z.u")
    d2 = Diagram()
    d2.add("src", Constant(1.0))
    d2.add("sum", Sum("+-"))
    d2.add("sub", Subsystem(inner2, inputs={"u": "g.u"}, outputs={"y": "z.y"}))
    d2.connect("src.y", "sum.u1")
    d2.connect("sum.y", "sub.u")
    d2.connect("sub.y", "sum.u2")
    r = d2.run(0.003)
    np.testing.assert_array_equal(r["sub.z.y"], [0.0, 2.0, -2.0, 6.0])


def test_units_sample_periods_and_ports_are_checked_through_a_subsystem():
    inner = Diagram()
    inner.add("g", Gain(1.0, input_unit="rad"))
    inner.add("z", UnitDelay(sample_period=1.5e-3))
    inner.connect("g.y", "z.u")
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("sub", Subsystem(inner, inputs={"u": "g.u"}, outputs={"y": "z.y"}))
    d.connect("src.y", "sub.u")
    d.connect("sub.y", "sub.v")
    with pytest.raises(DiagramError) as info:
        d.check()
    problems = info.value.problems
    assert problems[0] == (
        "connection 'sub.y -> sub.v': subsystem 'sub' has no input port 'v' (input ports: u)"
    )
    assert any(p.startswith("block 'sub.z' (UnitDelay): sample_period 0.0015 s is not an "
                            "integer multiple of the step") for p in problems)  # fmt: skip
    assert any(p.startswith("connection 'src.y -> sub.g.u': output 'src.y' has no declared "
                            "unit") for p in problems)  # fmt: skip
    with pytest.raises(ValueError, match="input 'u' maps to 'h.u' but the inner diagram has "
                       r"no block 'h' \(blocks: g, z\)"):  # fmt: skip
        Subsystem(inner, inputs={"u": "h.u"})
    with pytest.raises(ValueError, match=r"'g' has no output port 'x' \(output ports: y\)"):
        Subsystem(inner, outputs={"y": "g.x"})


def test_one_inner_diagram_in_two_subsystems_is_refused():
    inner = Diagram()
    inner.add("z", UnitDelay())
    d = Diagram()
    d.add("a", Subsystem(inner, inputs={"u": "z.u"}, outputs={"y": "z.y"}))
    d.add("b", Subsystem(inner, inputs={"u": "z.u"}, outputs={"y": "z.y"}))
    d.connect("a.y", "b.u")
    d.connect("b.y", "a.u")
    with pytest.raises(DiagramError, match="blocks 'a.z' and 'b.z' are one UnitDelay instance"):
        d.check()


FILE = """\
connections = ["ref.y -> ctl.r", "plant.y -> ctl.y", "ctl.u -> plant.u"]
[run]
step = 1e-3
t_end = 0.3
[blocks.ref]
type = "Step"
time = 0.01
final = 0.5
unit = "rad"
[blocks.plant]
type = "LinearPlant"
num = [0.5269]
den = [0.001573, 1.0, 0.0]
input_unit = "V"
output_unit = "rad"
[blocks.ctl]
type = "Subsystem"
inputs = { r = "err.u1", y = "err.u2" }
outputs = { u = "stage.u" }
connections = ["err.y -> stage.e"]
[blocks.ctl.blocks.err]
type = "Sum"
signs = "+-"
[blocks.ctl.blocks.stage]
type = "Subsystem"
inputs = { e = "kp.u" }
outputs = { u = "sat.y" }
connections = ["kp.y -> sat.u"]
[blocks.ctl.blocks.stage.blocks.kp]
type = "Gain"
k = 20.0
input_unit = "rad"
output_unit = "V"
[blocks.ctl.blocks.stage.blocks.sat]
type = "Saturation"
lower = -5.0
upper = 5.0
"""


def test_a_file_with_inline_and_file_subsystems_equals_the_flat_loop(tmp_path):
    flat = flat_loop().run(0.3)
    inline = loads_diagram(FILE).run()
    np.testing.assert_array_equal(inline["plant.y"], flat["plant.y"])
    assert loads_diagram(FILE).block_types["ctl"] == "Subsystem"
    # the controller in a file of its own, found relative to the outer file
    (tmp_path / "ctl.toml").write_text(
        'connections = ["err.y -> kp.u", "kp.y -> sat.u"]\n'
        '[blocks.err]\ntype = "Sum"\nsigns = "+-"\n'
        '[blocks.kp]\ntype = "Gain"\nk = 20.0\ninput_unit = "rad"\noutput_unit = "V"\n'
        '[blocks.sat]\ntype = "Saturation"\nlower = -5.0\nupper = 5.0\n'
    )
    outer = FILE[: FILE.index("[blocks.ctl]")] + (
        '[blocks.ctl]\ntype = "Subsystem"\nfile = "ctl.toml"\n'
        'inputs = { r = "err.u1", y = "err.u2" }\noutputs = { u = "sat.y" }\n'
    )
    (tmp_path / "outer.toml").write_text(outer)
    from_file = load_diagram(tmp_path / "outer.toml").run()
    np.testing.assert_array_equal(from_file["plant.y"], flat["plant.y"])
    np.testing.assert_array_equal(from_file["ctl.sat.y"], flat["sat.y"])


def test_subsystem_file_errors_name_the_nested_block_and_line(tmp_path):
    kp = '[blocks.ctl.blocks.stage.blocks.kp]\ntype = "Gain"\n'
    bad = FILE.replace(kp + "k = 20.0", kp + "gain = 20.0")
    with pytest.raises(DiagramFileError) as info:
        loads_diagram(bad, source="d.toml")
    line = bad.splitlines().index("gain = 20.0") + 1
    assert str(info.value).startswith(
        f"d.toml:{line}: unknown key 'gain' in block 'ctl.stage.kp' (Gain); accepted: k, "
    )
    with pytest.raises(DiagramFileError, match=r"d.toml:\d+: block 'ctl': subsystem input 'r' maps "
                       "to 'erx.u1' but the inner diagram has no block 'erx'"):  # fmt: skip
        loads_diagram(FILE.replace('r = "err.u1"', 'r = "erx.u1"'), source="d.toml")
    both = FILE.replace(
        'outputs = { u = "stage.u" }', 'outputs = { u = "stage.u" }\nfile = "x.toml"'
    )
    with pytest.raises(DiagramFileError, match="block 'ctl' .Subsystem.: give either file = "
                       '"inner.toml" or inline blocks, not both'):  # fmt: skip
        loads_diagram(both, source="d.toml", base_dir=tmp_path)
    missing = (
        FILE[: FILE.index("[blocks.ctl]")] + '[blocks.ctl]\ntype = "Subsystem"\nfile = "no.toml"\n'
    )
    with pytest.raises(DiagramFileError, match="cannot read the diagram file"):
        loads_diagram(missing, source="d.toml", base_dir=tmp_path)


def test_a_subsystem_outport_is_logged_by_its_outer_name():
    from nnpid_cosim.blocks import Constant, Gain
    from nnpid_cosim.diagram import Diagram, DiagramError, Subsystem

    inner = Diagram()
    inner.add("g", Gain(2.0))
    deeper = Diagram()
    deeper.add("stage", Subsystem(inner, inputs={"u": "g.u"}, outputs={"y": "g.y"}))
    d = Diagram()
    d.add("c", Constant(1.5, unit="rad"))
    d.add("ctl", Subsystem(deeper, inputs={"u": "stage.u"}, outputs={"out": "stage.y"}))
    d.connect("c.y", "ctl.u")
    r = d.run(0.002, record=["ctl.out", "c.y"])
    assert r.signals == ["ctl.out", "c.y"]
    assert r["ctl.out"].tolist() == [3.0, 3.0, 3.0] and r.units["ctl.out"] == "rad"
    assert d.run(0.002, record=["ctl.stage.y"])["ctl.stage.y"].tolist() == [3.0, 3.0, 3.0]
    with pytest.raises(DiagramError, match=r"record: 'ctl.out' shows 'ctl.stage.g.y', which is "
                       r"also named; record it once"):  # fmt: skip
        d.run(0.002, record=["ctl.out", "ctl.stage.g.y"])
