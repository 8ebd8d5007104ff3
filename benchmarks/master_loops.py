"""The loops that ``bench_master.py`` times: pass-through chains, a linear PID loop, the arm.

Each builder returns a diagram, or a callable that runs one 5 s loop and returns its
trajectory (so that the two sides of a comparison can be checked to agree): the master's
loops (:func:`linear_master`, :func:`arm_master`) and python-control's
``input_output_response`` on the equivalent all-discrete interconnection
(:func:`linear_python_control`, :func:`arm_python_control`). Times in s, angles in rad.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np

from nnpid_cosim.blocks import Block, Constant, LinearPlant, Port, Step, Sum
from nnpid_cosim.diagram import Diagram

H = 1e-3  # s: the step of every loop
T_END = 5.0  # s


class Pass(Block):
    """A feedthrough block that does no work (returns a cached dict)."""

    direct_feedthrough = True

    def __init__(self) -> None:
        self.input_ports = {"u": Port(1)}
        self.output_ports = {"y": Port(1)}
        self._out = {"y": np.zeros(1)}

    def outputs(self, t, inputs):
        return self._out


class PassWithStep(Pass):
    """The same, with a (no-op) ``step`` that the master must call."""

    def step(self, t, h, inputs):
        pass


# --------------------------------------------------------------------------- linear loop

KP, KI, KD = 20.0, 5.0, 0.05  # V/rad, V/(rad s), V s/rad
JOINT = control.tf([0.5269], [0.001573, 1.0, 0.0])  # rad per V, one arm joint


class PID(Block):
    """u = kp e + ki Ts sum e + kd (e - e_prev)/Ts, saturated to +-5 V; sampled at Ts = h."""

    direct_feedthrough = True
    sample_period = H

    def __init__(self) -> None:
        self.input_ports = {"e": Port(1, "rad")}
        self.output_ports = {"u": Port(1, "V")}

    def initialize(self, t0):
        self.z = 0.0
        self.e_prev = 0.0

    def outputs(self, t, inputs):
        e = inputs["e"][0]
        u = KP * e + KI * (self.z + H * e) + KD * (e - self.e_prev) / H
        return {"u": np.array([min(max(u, -5.0), 5.0)])}

    def step(self, t, h, inputs):
        e = inputs["e"][0]
        self.z += H * e
        self.e_prev = e


def linear_master() -> Callable[[], np.ndarray]:
    """Build the loop; return the run (timed) as a callable."""
    d = Diagram(step=H)
    d.add("ref", Step(time=0.0, final=0.5, unit="rad"))
    d.add("err", Sum("+-"))
    d.add("pid", PID())
    d.add("joint", LinearPlant(JOINT, input_unit="V", output_unit="rad"))
    d.connect("ref.y", "err.u1")
    d.connect("joint.y", "err.u2")
    d.connect("err.y", "pid.e")
    d.connect("pid.u", "joint.u")
    return lambda: d.run(T_END, mode="normal")["joint.y"]


def linear_python_control() -> Callable[[], np.ndarray]:
    """Build the same loop with control.interconnect; return the (timed) response."""

    def upd(t, x, u, params):
        return np.array([x[0] + H * u[0], u[0]])

    def out(t, x, u, params):
        e = u[0]
        v = KP * e + KI * (x[0] + H * e) + KD * (e - x[1]) / H
        return np.array([min(max(v, -5.0), 5.0)])

    pid = control.nlsys(upd, out, inputs="e", outputs="u", states=2, dt=H, name="pid")
    plant = control.ss(control.c2d(control.ss(JOINT), H, "zoh"), inputs="u", outputs="y",
                       name="joint")  # fmt: skip
    err = control.summing_junction(inputs=["r", "-y"], output="e", dt=H, name="err")
    loop = control.interconnect([pid, plant, err], inputs="r", outputs="y")
    n = round(T_END / H) + 1
    T = np.arange(n) * H
    U = np.full(n, 0.5)
    return lambda: control.input_output_response(loop, T, U).outputs


# --------------------------------------------------------------------------- arm loop


def arm_diagram(controller: Block | None = None) -> Diagram:
    """The arm loop: a constant reference, the controller (default the paper's PID)."""
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers import PID as ArmPID
    from nnpid_cosim.plants import Q_REF

    d = Diagram(step=H)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", controller if controller is not None else ArmPID())
    d.add("arm", ArmPlantBlock(h=H))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


def arm_master(backend: str = "compiled") -> Callable[[], np.ndarray]:
    from nnpid_cosim.controllers import PID as ArmPID

    d = arm_diagram(ArmPID(backend=backend))
    return lambda: d.run(T_END, mode="normal")["arm.q"]


def arm_python_control(backend: str = "compiled") -> Callable[[], np.ndarray]:
    from nnpid_cosim.controllers import PID as ArmPID
    from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmPlant

    plant = ArmPlant(h=H)
    ctl = ArmPID(backend=backend)
    ctl_sys = ctl.as_iosys(name="ctl")

    def upd(t, x, u, params):
        return plant.step(x, u[:4], u[4:])

    def out(t, x, u, params):
        return x[:4]

    arm = control.nlsys(
        upd, out, states=12, dt=H, name="arm",
        inputs=[f"u[{j}]" for j in range(1, 5)] + [f"tau_d[{j}]" for j in range(1, 5)],
        outputs=[f"q[{j}]" for j in range(1, 5)],
    )  # fmt: skip
    loop = control.interconnect(
        [ctl_sys, arm],
        connections=[
            *[[f"ctl.y[{j}]", f"arm.q[{j}]"] for j in range(1, 5)],
            *[[f"arm.u[{j}]", f"ctl.u[{j}]"] for j in range(1, 5)],
        ],
        inplist=[f"ctl.r[{j}]" for j in range(1, 5)] + [f"arm.tau_d[{j}]" for j in range(1, 5)],
        outlist=[f"arm.q[{j}]" for j in range(1, 5)],
    )
    n = round(T_END / H) + 1
    T = np.arange(n) * H
    U = np.zeros((8, n))
    U[:4] = np.asarray(Q_REF)[:, None]
    x_plant = plant.initial_state(Q0_HANGING)
    X0 = np.concatenate([ctl_sys.x0 if hasattr(ctl_sys, "x0") else ctl.iosys_x0(), x_plant])
    return lambda: control.input_output_response(loop, T, U, X0).outputs.T


class Stub(Block):
    """A block with given ports and feedthrough that does no work (cached outputs)."""

    def __init__(self, ins: dict, outs: dict, feedthrough: bool) -> None:
        self.input_ports = {k: Port(w) for k, w in ins.items()}
        self.output_ports = {k: Port(w) for k, w in outs.items()}
        self.direct_feedthrough = feedthrough
        self._out = {k: np.zeros(w) for k, w in outs.items()}

    def outputs(self, t, inputs):
        return self._out

    def step(self, t, h, inputs):
        pass
