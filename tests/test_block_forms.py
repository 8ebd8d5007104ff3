"""Blocks own their accelerated form, and the master knows only the block contract.

Each block's ``symbolic_step`` is declared on :class:`~nnpid_cosim.blocks.base.Block` and
defined in the block's own file; :data:`~nnpid_cosim.diagram.symbolic.ACCELERATED_BLOCKS` is
derived from the library. Checked here: the derived list against the file registry, a block
of one's own in accelerated mode against its closed-form response, the rule that a subclass
overriding a reproduced method does not inherit the form, the arm's step errors (one message
builder in ``plants/checks.py`` for the block and its form), and the optional capabilities
the master reads, declared on ``Block`` rather than probed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, BlockError, Gain, Port, Pulse, Step, TorquePulse
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.blocks.base import HasState, PacksState
from nnpid_cosim.blocks.symbolic_step import SymbolicStep
from nnpid_cosim.controllers import CONTROLLERS
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.diagram.symbolic import ACCELERATED_BLOCKS, has_symbolic_form, symbolic_form
from nnpid_cosim.files.block_registry import default_registry
from nnpid_cosim.plants.checks import newton_message, payload_message

DIAGRAM = Path(__file__).resolve().parents[1] / "nnpid_cosim" / "diagram"


def _defines_symbolic_step(cls: type) -> bool:
    return any("symbolic_step" in k.__dict__ for k in cls.__mro__ if k is not Block)


def test_accelerated_blocks_are_the_registered_block_classes_that_define_symbolic_step():
    classes = set()
    for name in default_registry.names():
        factory = default_registry.get(name)[0]
        target = getattr(factory, "__self__", factory)  # LinearPlant.from_data
        if isinstance(target, type) and issubclass(target, Block):
            classes.add(target)
    classes |= {cls for cls, _ in CONTROLLERS.values()}
    expected = {c.__name__ for c in classes if _defines_symbolic_step(c)}
    assert set(ACCELERATED_BLOCKS) == expected
    assert len(ACCELERATED_BLOCKS) == len(set(ACCELERATED_BLOCKS))
    assert {"Constant", "Gain", "LinearPlant", "ArmPlantBlock", "PID", "NNPIDAC", "Mux"} <= expected
    assert "NMPC" in expected  # its SQP is part of its law
    assert not {"Drive", "FMUBlock", "PayloadChange", "SineReference"} & expected


class _Leaky(Block):
    """``x+ = a x + b u``, ``y = x``: a first-order discrete filter of one's own."""

    input_ports = {"u": Port(1, "1")}
    output_ports = {"y": Port(1, "1")}
    symbolic_methods = ("initialize", "outputs", "step")

    def __init__(self, a: float, b: float) -> None:
        self.a, self.b = a, b
        self.x = np.zeros(1)
        self.inline_seen: list[bool] = []

    def initialize(self, t0):
        self.x = np.zeros(1)

    def outputs(self, t, inputs):
        return {"y": self.x.copy()}

    def step(self, t, h, inputs):
        self.x = self.a * self.x + self.b * inputs["u"]

    def symbolic_step(self, h, *, inline=False):
        self.inline_seen.append(inline)

        def set_state(x):
            self.x = np.array(x, dtype=float)

        return SymbolicStep(
            ("Leaky",), self.x.copy(), np.array([self.a, self.b]),
            outputs=lambda t, x, p, ins, tab: {"y": x},
            update=lambda t, x, p, ins, tab: (p[0] * x + p[1] * ins["u"], None),
            set_state=set_state,
        )  # fmt: skip


def test_a_block_of_ones_own_runs_accelerated_to_its_closed_form_response():
    h, a, b = 0.01, 0.5, 0.25
    d = Diagram(step=h)
    d.add("src", Step(time=0.1, final=2.0))
    leak = d.add("leak", _Leaky(a, b))
    d.connect("src.y", "leak.u")
    fast = d.run(0.5, mode="accelerated", compile="inline")
    assert leak.inline_seen == [True]  # the master passes its compile option on
    # u = 2 from sample 10 on; y_k = x_k = 2 b (1 - a^(k - 10)) / (1 - a) after it
    k = np.arange(len(fast.time))
    n = np.clip(k - 10, 0, None)
    expected = 2.0 * b * (1.0 - a**n) / (1.0 - a)
    np.testing.assert_allclose(fast["leak.y"], expected, rtol=0, atol=1e-15)
    assert leak.x[0] == pytest.approx(expected[-1], abs=1e-15)  # its state after the last step


def test_a_subclass_overriding_a_reproduced_method_does_not_inherit_the_form():
    class LoudGain(Gain):
        def outputs(self, t, inputs):
            return {"y": 2.0 * super().outputs(t, inputs)["y"]}

    class OddPulse(Pulse):
        def is_on(self, t):
            return not super().is_on(t)

    class Tweaked(_Leaky):
        def step(self, t, h, inputs):
            self.x = self.x + inputs["u"]

    class Named(_Leaky):  # changes nothing the form reproduces
        label = "named"

    assert not has_symbolic_form(LoudGain(2.0))
    with pytest.raises(TypeError, match=r"^LoudGain has no symbolic form; accepted: Constant, "):
        symbolic_form(LoudGain(2.0), 0.01)
    assert TorquePulse().has_symbolic_step()
    odd = OddPulse()
    assert not odd.has_symbolic_step() and has_symbolic_form(odd)
    assert symbolic_form(odd, 0.01).key[0] == "tabulated"  # a source: its outputs tabulated
    assert not has_symbolic_form(Tweaked(0.5, 1.0))
    assert has_symbolic_form(Named(0.5, 1.0))


def test_the_arm_and_its_form_raise_the_step_errors_of_plants_checks():
    assert payload_message(0.2, 0.0) is None
    assert payload_message(-1.0, 0.01) == (
        "ArmPlantBlock input payload = -1.0 kg at t = 0.01 s is out of range; accepted: [0, 50] kg"
    )
    assert newton_message(1e-3, 1e-6, 0.05) == (
        "the Radau step did not converge (Newton residual 0.001 rad/s > 1e-06); use more "
        "substeps or a shorter step than h = 0.05 s"
    )
    arm = ArmPlantBlock(payload_input=True)
    arm.initialize(0.0)
    with pytest.raises(BlockError) as stepped:
        arm.step(0.01, 0.01, {"u": np.zeros(4), "tau_d": np.zeros(4), "payload": [-1.0]})
    assert str(stepped.value) == payload_message(-1.0, 0.01)
    arm.initialize(0.0)
    form = arm.symbolic_step(0.05, inline=True)  # inline: no library to load
    ticks = np.array([0, 1, 2])
    inputs = {"x": np.zeros((3, 12)), "u": np.zeros((3, 4)), "tau_d": np.zeros((3, 4))}
    inputs["payload"] = np.array([[0.1], [0.1], [-1.0]])
    inputs["t"] = np.array([0.0, 0.05, 0.1])
    newton = form.check(np.array([[0.0], [1e-3], [0.0]]), inputs, ticks)
    assert newton[0] == 1 and str(newton[1]) == newton_message(1e-3, 1e-6, 0.05)
    payload = form.check(np.zeros((3, 1)), inputs, ticks)
    assert payload[0] == 2 and isinstance(payload[1], BlockError)
    assert str(payload[1]) == payload_message(-1.0, 0.1)


def test_the_optional_capabilities_are_declared_on_block():
    class Bare(Block):
        output_ports = {"y": Port(1)}

    bare = Bare()
    assert bare.port_hint("input", "u") is None
    assert bare.infer_widths({"u": 3}) is False
    assert bare.constant_outputs is False
    assert bare.diagnostic_names is None and bare.diagnostics is None
    assert bare.optional_inputs == frozenset() and bare.unconnected_hint is None
    assert not bare.has_symbolic_step()
    with pytest.raises(NotImplementedError, match="^Bare has no symbolic form$"):
        bare.symbolic_step(0.01)
    assert not bare.has_jacobians() and bare.state_names() is None
    assert bare.linearization_refusal() is None
    with pytest.raises(NotImplementedError, match="^Bare has no Jacobians of its own$"):
        bare.jacobians(0.0, 0.01, {})
    assert not bare.takes_settings() and bare.settings == ()
    assert not isinstance(bare, HasState) and not isinstance(bare, PacksState)
    arm = ArmPlantBlock()
    assert arm.has_jacobians() and isinstance(arm, HasState) and not isinstance(arm, PacksState)
    assert arm.state_names()[0] == "q[1]" and len(arm.state_names()) == 12
    pid = CONTROLLERS["pid"][0]()
    assert isinstance(pid, PacksState) and not pid.has_jacobians()


class _Scaled(Block):
    """A gain of one's own whose factor a variant may change (``set_setting``)."""

    input_ports = {"u": Port(1)}
    output_ports = {"y": Port(1)}
    direct_feedthrough = True
    settings = ("factor",)

    def __init__(self) -> None:
        self.factor = 2.0

    def outputs(self, t, inputs):
        return {"y": self.factor * inputs["u"]}

    def set_setting(self, name, value):
        if not float(value) > 0:
            raise ValueError(f"factor must be > 0, got {value!r}")
        self.factor = float(value)


def test_a_block_of_ones_own_takes_the_settings_it_declares_in_a_variant():
    from nnpid_cosim.blocks import Constant
    from nnpid_cosim.diagram import DiagramError

    d = Diagram(step=0.1)
    d.add("ref", Constant(3.0))
    d.add("g", _Scaled())
    d.connect("ref.y", "g.u")
    undo = d.apply({"g.factor": 5.0})
    assert undo == {"g.factor": 2.0} and d.blocks["g"].factor == 5.0
    assert d.run(0.2, mode="normal")["g.y"][-1] == 15.0
    with pytest.raises(DiagramError, match="factor must be > 0, got -1"):
        d.apply({"g.factor": -1})
    assert d.blocks["g"].factor == 5.0  # a refused value leaves the setting as it was
    d.apply(undo)
    assert d.blocks["g"].factor == 2.0


def test_the_weight_check_declares_its_vectorised_form_and_a_plain_check_none():
    from nnpid_cosim.diagram.watch import (
        VectorisedCheck,
        WeightCheck,
        vectorised_form,
        weight_check,
    )

    class Louder(WeightCheck):
        def __call__(self, block):
            return None

    assert vectorised_form(weight_check(7.5)) == ("w", 7.5)
    assert isinstance(weight_check(), VectorisedCheck)
    assert vectorised_form(lambda block: None) is None
    assert vectorised_form(Louder()) is None  # redefines the call, not the form


CAPABILITIES = {
    "symbolic_step", "get_state", "set_state", "port_hint", "optional_inputs",
    "unconnected_hint", "infer_widths", "constant_outputs", "diagnostics",
    "diagnostic_names", "feedthrough_outputs", "log_ports", "learning_block", "jacobians",
    "state_names", "linearization_refusal", "pack_state", "unpack_state", "_pending",
    "set_setting", "get_setting", "settings", "vectorised", "input_ports", "output_ports",
    "_runner", "_finalizers",
}  # fmt: skip


def test_the_master_probes_no_block_capability():
    """No ``getattr``/``hasattr`` of a capability name in the master."""
    found = []
    for path in sorted(DIAGRAM.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr")
                and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant)
                and node.args[1].value in CAPABILITIES
            ):
                found.append(f"{path.name}:{node.lineno} {node.args[1].value}")
    assert not found
