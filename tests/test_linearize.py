"""Diagram.linearize: exact for LinearPlants, the arm against plants.linear.linearize, the
closed loop against an independent assembly, and the refusals."""

from __future__ import annotations

import control
import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Constant, Gain, LinearPlant, Port, Sum, UnitDelay
from nnpid_cosim.diagram import Diagram, DiagramError

H = 1e-3


def test_a_diagram_of_linear_plants_gives_their_zoh_discretisation_exactly():
    g1 = control.tf([2.0], [0.05, 1.0])
    g2 = control.ss([[0.0, 1.0], [-40.0, -3.0]], [[0.0], [1.0]], [[1.0, 0.0]], 0.0)
    d = Diagram(step=H)
    d.add("u", Constant(0.3))
    d.add("p1", LinearPlant(g1))
    d.add("k", Gain(-1.5))
    d.add("p2", LinearPlant(g2, x0=[0.1, -0.2]))
    d.connect("u.y", "p1.u")
    d.connect("p1.y", "k.u")
    d.connect("k.y", "p2.u")
    sys = d.linearize(["p1.u"], ["p2.y", "p1.y"], at=0.05)
    d1, d2 = control.c2d(control.ss(g1), H, "zoh"), control.c2d(g2, H, "zoh")
    # the series connection of the two ZOH discretisations, assembled by hand
    A = np.block([[d1.A, np.zeros((1, 2))], [d2.B @ (-1.5 * d1.C), d2.A]])
    B = np.vstack([d1.B, np.zeros((2, 1))])
    C = np.block([[np.zeros((1, 1)), d2.C], [d1.C, np.zeros((1, 2))]])
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B, B)
    np.testing.assert_array_equal(sys.C, C)
    np.testing.assert_array_equal(sys.D, np.zeros((2, 1)))
    assert sys.dt == H
    assert sys.input_labels == ["p1_u"] and sys.output_labels == ["p2_y", "p1_y"]
    assert sys.state_labels == ["p1_x[1]", "p2_x[1]", "p2_x[2]"]
    assert sys.jacobians == {"u": "constant", "p1": "exact", "k": "exact", "p2": "exact"}


class Square(Block):
    """y = x^2 with x+ = x + h u: a block linearised by finite differences."""

    def __init__(self) -> None:
        self.input_ports = {"u": Port(1)}
        self.output_ports = {"y": Port(1)}
        self.x = 1.0

    def initialize(self, t0):
        self.x = 1.0

    def outputs(self, t, inputs):
        return {"y": np.array([self.x**2])}

    def step(self, t, h, inputs):
        self.x += h * float(inputs["u"][0])

    def get_state(self):
        return np.array([self.x])

    def set_state(self, x):
        self.x = float(x[0])


def test_finite_differences_where_a_block_has_no_jacobians_and_the_feedback_composes():
    d = Diagram(step=0.1)
    d.add("ref", Constant(2.0))
    d.add("err", Sum("+-"))
    d.add("sq", Square())
    d.add("z", UnitDelay())
    d.connect("ref.y", "err.u1")
    d.connect("z.y", "err.u2")
    d.connect("err.y", "sq.u")
    d.connect("sq.y", "z.u")
    sys = d.linearize(["sq.u"], ["sq.y"], at={"sq": [3.0], "z": [0.5]})
    # x+ = x + h (r - z + du), z+ = x^2, y = x^2: at x = 3
    np.testing.assert_allclose(sys.A, [[1.0, -0.1], [6.0, 0.0]], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sys.B, [[0.1], [0.0]], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sys.C, [[6.0, 0.0]], rtol=1e-9)
    assert sys.jacobians["sq"] == "finite differences" and sys.jacobians["z"] == "exact"
    assert d.blocks["sq"].x == 3.0  # the operating point is left as it was


def test_refusals_name_the_port_or_the_block():
    d = Diagram()
    d.add("c", Constant(1.0))
    d.add("p", LinearPlant(control.tf([1.0], [1.0, 1.0])))
    d.add("slow", UnitDelay(sample_period=2e-3))
    d.connect("c.y", "p.u")
    d.connect("p.y", "slow.u")
    with pytest.raises(DiagramError) as info:
        d.linearize(["p.v"], ["p.z"])
    problems = info.value.problems
    assert problems[0] == "linearize: no input port 'p.v'; input ports: p.u, slow.u"
    assert problems[1].startswith("linearize: no output port 'p.z'; output ports: c.y, p.y, ")
    assert "block 'slow' (UnitDelay) runs every 2 steps" in problems[2]


@pytest.fixture(scope="module")
def arm_point():
    plants = pytest.importorskip("nnpid_cosim.plants")
    from nnpid_cosim.plants.arm import shared_model
    from nnpid_cosim.plants.linear import linearize

    params = plants.ArmParameters(payload=1.0)
    q0 = np.array([0.3, -0.8, 0.6, 0.2])
    # an equilibrium: at rest at q0, the holding command's current carrying gravity
    u_hold = shared_model().holding_command(q0, params)
    current = shared_model().quasi_static_current(np.zeros(4), u_hold, params.to_vector())
    i_hold = np.asarray(current).ravel()
    x_op = np.concatenate([q0, np.zeros(4), i_hold])
    ref = control.c2d(linearize(params, q0), H, "zoh")  # default u_op: the holding command
    return params, q0, x_op, u_hold, ref


def test_the_arm_matches_plants_linear_linearize_discretised(arm_point):
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    params, q0, x_op, u_hold, ref = arm_point
    d = Diagram(step=H)
    d.add("u", Constant(u_hold, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", ArmPlantBlock(parameters=params, q0=q0))
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    sys = d.linearize(["arm.u", "arm.tau_d"], ["arm.q", "arm.qd", "arm.i"], at={"arm": x_op})
    assert sys.jacobians["arm"] == "CasADi Jacobian"
    assert (
        sys.state_labels[:2] == ["arm_q[1]", "arm_q[2]"] and sys.input_labels[4] == "arm_tau_d[1]"
    )
    np.testing.assert_array_equal(sys.C, ref.C)
    np.testing.assert_array_equal(sys.D, ref.D)
    # the mechanical modes agree to the accuracy of the plant's integrator: Radau IIA's
    # R(z) = exp(z) + O(z^6), 4e-4 for the fastest of them (z = h lambda ~ -1.2), 1e-7 for
    # the slow ones; the electrical modes (tau_e of some 25 us) are gone within one step in
    # both: exp(-h/tau_e) ~ 1e-17 for ZOH, R(z) ~ 1e-3 for the plant's L-stable scheme
    ours, exact = (np.sort(np.abs(np.linalg.eigvals(M))) for M in (sys.A, ref.A))
    np.testing.assert_allclose(ours[4:], exact[4:], rtol=5e-4)
    np.testing.assert_allclose(ours[6:], exact[6:], rtol=1e-6)
    assert ours[:4].max() < 2e-3 and exact[:4].max() < 1e-12
    # and so do the responses u -> q below 50 Hz
    for f in (0.1, 1.0, 10.0, 50.0):
        z = np.exp(2j * np.pi * f * H)
        a, b = sys(z)[:4, :4], ref(z)[:4, :4]
        np.testing.assert_allclose(a, b, rtol=2e-3, atol=1e-9 * np.abs(b).max())


def test_the_arm_loop_matches_an_independent_assembly(arm_point):
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers import make_controller

    params, q0, x_op, u_hold, ref = arm_point
    d = Diagram(step=H)
    d.add("ref", Constant(q0, unit="rad"))
    d.add("ctl", make_controller("pid"))
    d.add("ff", Constant(u_hold, unit="V"))  # gravity feedforward: the loop at equilibrium
    d.add("sum", Sum("++", width=4))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", ArmPlantBlock(parameters=params, q0=q0))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "sum.u1")
    d.connect("ff.y", "sum.u2")
    d.connect("sum.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    sys = d.linearize(["arm.tau_d"], ["arm.q"], at={"arm": x_op})
    assert sys.jacobians["ctl"] == "finite differences"
    # python-control's own linearisation of the controller, closed by hand around ref
    ctl = d.blocks["ctl"]
    lc = control.linearize(ctl.as_iosys(), ctl.iosys_x0(), np.concatenate([q0, q0]))
    Ac, By, Cc, Dy = lc.A, lc.B[:, 4:], lc.C, lc.D[:, 4:]
    Ap, Bu, Cq = ref.A, ref.B[:, :4], ref.C[:4]
    A_cl = np.block([[Ap + Bu @ Dy @ Cq, Bu @ Cc], [By @ Cq, Ac]])
    ours = np.sort_complex(np.linalg.eigvals(sys.A))
    exact = np.sort_complex(np.linalg.eigvals(A_cl))
    slow = np.abs(exact) > 0.01
    np.testing.assert_allclose(ours[np.abs(ours) > 0.01], exact[slow], rtol=1e-3)
    assert np.all(np.abs(ours) < 1.0)  # the loop is stable at the pose
