"""Blocks and diagrams shared by the Diagram tests (not a test module): a clock, a spy that
records its calls, and a first-order loop."""

from __future__ import annotations

import control
import numpy as np

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    Port,
    Sum,
)
from nnpid_cosim.diagram import (
    Diagram,
)

__all__ = ["Clock", "Spy", "first_order_loop"]


class Clock(Block):
    """Outputs the sample time t."""

    def __init__(self):
        self.input_ports = {}
        self.output_ports = {"t": Port(1, "s")}

    def outputs(self, t, inputs):
        return {"t": np.array([t])}


class Spy(Block):
    """Counts its calls; a sampled, non-feedthrough block whose output is its step count."""

    def __init__(self, sample_period=None, feedthrough=False):
        self.sample_period = sample_period
        self.direct_feedthrough = feedthrough
        self.input_ports = {"u": Port(1)}
        self.output_ports = {"n": Port(1)}
        self.calls = []
        self.terminated = 0

    def initialize(self, t0):
        self.n = 0
        self.calls = []

    def outputs(self, t, inputs):
        self.calls.append(("outputs", t, None if inputs is None else float(inputs["u"][0])))
        return {"n": np.array([float(self.n)])}

    def step(self, t, h, inputs):
        self.calls.append(("step", t, h))
        self.n += 1

    def terminate(self):
        self.terminated += 1


def first_order_loop(h, kp, K, tau, r, x0=0.0):
    """ref -> sum -> gain -> plant K/(tau s + 1), unity feedback."""
    d = Diagram(step=h)
    d.add("ref", Constant(r))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(kp))
    d.add("plant", LinearPlant(control.ss(-1 / tau, K / tau, 1.0, 0.0), x0=[x0]))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "plant.u")
    return d


#: A diagram file whose LinearPlant overflows to inf at t = 0.2 s (a NaN/Inf failure with a
#: partial trace), shared by the command-line, outputs and studio tests.
NAN_DIAGRAM = """connections = ["z.y -> c.u", "c.y -> g.u"]
[run]
step = 0.1
t_end = 1.0
[blocks.z]
type = "Constant"
[blocks.c]
type = "LinearPlant"
A = [[1.0e200]]
B = [[0.0]]
C = [[1.0]]
dt = 0.1
x0 = [1.0]
[blocks.g]
type = "Gain"
"""
