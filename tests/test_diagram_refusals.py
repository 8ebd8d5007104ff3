"""The refusals of Diagram.check (named, every problem at once) and the per-port
feedthrough: a loop through a non-feedthrough output runs, through a feedthrough one it is
an algebraic loop."""

from __future__ import annotations

import numpy as np
import pytest
from diagram_helpers import Clock, Spy

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    Port,
    Sum,
    UnitDelay,
)
from nnpid_cosim.diagram import (
    Diagram,
    DiagramError,
)

# --------------------------------------------------------------------------- refusals


def _problem(d: Diagram, t_end: float = 0.1) -> str:
    with pytest.raises(DiagramError) as info:
        d.run(t_end)
    return str(info.value)


def test_refuses_an_unknown_block():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("nope.y", "g.u")
    assert _problem(d) == "connection 'nope.y -> g.u': no block named 'nope' (blocks: src, g)"


def test_refuses_unknown_ports_listing_the_ports():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("src.z", "g.u")
    assert "block 'src' (Constant) has no output port 'z' (output ports: y)" in _problem(d)
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("src.y", "g.x")
    msg = _problem(d)
    assert "block 'g' (Gain) has no input port 'x' (input ports: u)" in msg
    assert "block 'g' (Gain): input port 'u' is not connected" in msg


def test_refuses_an_unconnected_input():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("sum", Sum("+-"))
    d.connect("src.y", "sum.u1")
    assert _problem(d) == "block 'sum' (Sum): input port 'u2' is not connected"


def test_refuses_an_input_driven_twice():
    d = Diagram()
    d.add("a", Constant(1.0))
    d.add("b", Constant(2.0))
    d.add("g", Gain(2.0))
    d.connect("a.y", "g.u")
    d.connect("b.y", "g.u")
    assert _problem(d) == "input 'g.u' is driven twice: by 'a.y' and by 'b.y'"


def test_refuses_mismatched_widths():
    d = Diagram()
    d.add("c", Constant([1.0, 2.0]))
    d.add("g", Gain(2.0, width=1))
    d.connect("c.y", "g.u")
    assert _problem(d) == (
        "connection 'c.y -> g.u': width mismatch, output 'c.y' has width 2 but input 'g.u' "
        "has width 1"
    )


def test_refuses_a_sample_period_that_is_not_a_multiple_of_the_step():
    d = Diagram(step=1e-3)
    d.add("clock", Clock())
    d.add("spy", Spy(sample_period=1.5e-3))
    d.connect("clock.t", "spy.u")
    assert _problem(d) == (
        "block 'spy' (Spy): sample_period 0.0015 s is not an integer multiple of the step "
        "0.001 s (nearest: 0.001 s or 0.002 s)"
    )
    d = Diagram(step=1e-3)
    d.add("spy", Spy(sample_period=-1.0))
    d.add("clock", Clock())
    d.connect("clock.t", "spy.u")
    assert "sample_period must be a number > 0 (s) or None, got -1.0" in _problem(d)


def test_refuses_an_end_time_that_is_not_a_multiple_of_the_step():
    d = Diagram(step=1e-3)
    d.add("clock", Clock())
    assert _problem(d, 1.0005) == (
        "t_end = 1.0005 s is not t0 + a whole number of steps of 0.001 s (nearest: 1 s or 1.001 s)"
    )
    assert "must be at least one step" in _problem(d, 0.0)


def test_refuses_an_algebraic_loop_naming_its_blocks():
    d = Diagram()
    d.add("ref", Constant(1.0))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(2.0))
    d.add("ki", Gain(0.5))
    d.connect("ref.y", "err.u1")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "ki.u")
    d.connect("ki.y", "err.u2")
    msg = _problem(d)
    assert msg.startswith("algebraic loop through blocks 'err' -> 'kp' -> 'ki' -> 'err'")
    # the same loop broken by a block without direct feedthrough runs
    d2 = Diagram()
    d2.add("ref", Constant(1.0))
    d2.add("err", Sum("+-"))
    d2.add("kp", Gain(0.5))
    d2.add("z", UnitDelay(0.0))
    d2.connect("ref.y", "err.u1")
    d2.connect("err.y", "kp.u")
    d2.connect("kp.y", "z.u")
    d2.connect("z.y", "err.u2")
    y = d2.run(0.003)["z.y"]
    np.testing.assert_allclose(y, [0.0, 0.5, 0.25, 0.375])


def test_lists_every_problem_at_once():
    d = Diagram()
    d.add("s", Sum("++"))
    d.add("g", Gain(1.0))
    d.connect("x.y", "g.u")
    with pytest.raises(DiagramError) as info:
        d.run(0.1)
    assert len(info.value.problems) == 3
    assert str(info.value).startswith("the diagram has 3 problems:\n  - ")


def test_refuses_nonsense_when_building():
    d = Diagram()
    with pytest.raises(ValueError, match="no dots"):
        d.add("a.b", Constant(1.0))
    c = d.add("a", Constant(1.0))
    with pytest.raises(ValueError, match="already has a block named 'a'"):
        d.add("a", Constant(1.0))
    with pytest.raises(ValueError, match="already in the diagram as 'a'"):
        d.add("b", c)
    with pytest.raises(TypeError, match="must be an instance of nnpid_cosim.blocks.Block"):
        d.add("c", object())
    with pytest.raises(ValueError, match="'block.port'"):
        d.connect("a", "b.u")
    with pytest.raises(ValueError, match="step must be a finite number > 0"):
        Diagram(step=0.0)
    with pytest.raises(DiagramError, match="no blocks"):
        Diagram().run(1.0)
    with pytest.raises(
        DiagramError, match="record: no output port or logged signal 'a.z'; output ports: a.y"
    ):
        d.run(0.01, record=["a.z"])


class _StateAndPassThrough(Block):
    """y = x (a unit-delay state), z = u (direct feedthrough): only z depends on u."""

    direct_feedthrough = True
    feedthrough_outputs = frozenset({"z"})

    def __init__(self) -> None:
        self.input_ports = {"u": Port()}
        self.output_ports = {"y": Port(), "z": Port()}
        self.x = 0.0

    def initialize(self, t0: float) -> None:
        self.x = 0.0

    def outputs(self, t, inputs):
        z = np.nan if inputs is None else float(inputs["u"][0])
        return {"y": np.array([self.x]), "z": np.array([z])}

    def step(self, t, h, inputs) -> None:
        self.x = float(inputs["u"][0])


def test_feedthrough_counts_only_the_wired_feedthrough_outputs():
    # a loop closed through y (not feedthrough) runs: y is the previous sample's u
    d = Diagram()
    d.add("ref", Constant(1.0))
    d.add("err", Sum("+-"))
    d.add("blk", _StateAndPassThrough())
    d.connect("ref.y", "err.u1")
    d.connect("blk.y", "err.u2")
    d.connect("err.y", "blk.u")
    assert d.order().index("blk") < d.order().index("err")
    r = d.run(0.004)
    # e_k = 1 - e_{k-1}: 1, 0, 1, 0, 1
    np.testing.assert_array_equal(r["err.y"], [1.0, 0.0, 1.0, 0.0, 1.0])
    # the same loop closed through z (feedthrough) is an algebraic loop
    d2 = Diagram()
    d2.add("ref", Constant(1.0))
    d2.add("err", Sum("+-"))
    d2.add("blk", _StateAndPassThrough())
    d2.connect("ref.y", "err.u1")
    d2.connect("blk.z", "err.u2")
    d2.connect("err.y", "blk.u")
    assert _problem(d2).startswith("algebraic loop through blocks 'err' -> 'blk' -> 'err'")
    # without a loop the declared feedthrough holds: a recorded z is the same sample's u
    d4 = Diagram()
    d4.add("ref", Constant(3.0))
    d4.add("blk", _StateAndPassThrough())
    d4.connect("ref.y", "blk.u")
    np.testing.assert_array_equal(d4.run(0.002)["blk.z"], [3.0, 3.0, 3.0])
    # wired downstream only, z sees the input of the same sample
    d3 = Diagram()
    d3.add("ref", Constant(2.0))
    d3.add("blk", _StateAndPassThrough())
    d3.add("g", Gain(1.0))
    d3.connect("ref.y", "blk.u")
    d3.connect("blk.z", "g.u")
    np.testing.assert_array_equal(d3.run(0.002)["g.y"], [2.0, 2.0, 2.0])
