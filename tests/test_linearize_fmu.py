"""Diagram.linearize through a Model Exchange FMUBlock: RobotArm4.fmu against the analytical
plant (its exact linearisation, the ArmPlantBlock's CasADi Jacobian, the closed loop with a
PID), the FMU left as it was, and the Co-Simulation refusal."""

from __future__ import annotations

import control
import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, FMUBlock, Sum
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.blocks.fmu import linearization
from nnpid_cosim.blocks.fmu.errors import FMUError
from nnpid_cosim.diagram import Diagram, DiagramError

H = 1e-3
Q0 = np.array([0.3, -0.8, 0.6, 0.2])


@pytest.fixture(scope="module")
def point():
    """An equilibrium of the arm with 1 kg: at rest at Q0, holding command and its current;
    and the exact continuous linearisation there (plants.linear.linearize)."""
    from nnpid_cosim.plants import ArmParameters
    from nnpid_cosim.plants.arm import shared_model
    from nnpid_cosim.plants.linear import linearize

    params = ArmParameters(payload=1.0)
    u_hold = shared_model().holding_command(Q0, params)
    current = shared_model().quasi_static_current(np.zeros(4), u_hold, params.to_vector())
    x_op = np.concatenate([Q0, np.zeros(4), np.asarray(current).ravel()])
    return params, u_hold, x_op, linearize(params, Q0)


def me_block(path, **kwargs) -> FMUBlock:
    parameters = {"payload": 1.0, "q0": Q0, "model": 1}
    return FMUBlock(path, parameters=parameters, interface="model-exchange", **kwargs)


def open_plant(arm, u) -> Diagram:
    d = Diagram(step=H)
    d.add("u", Constant(u, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", arm)
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


def pid_loop(arm, u_hold) -> Diagram:
    from nnpid_cosim.controllers import make_controller

    d = Diagram(step=H)
    d.add("ref", Constant(Q0, unit="rad"))
    d.add("ctl", make_controller("pid"))
    d.add("ff", Constant(u_hold, unit="V"))  # gravity feedforward: the loop at equilibrium
    d.add("sum", Sum("++", width=4))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", arm)
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "sum.u1")
    d.connect("ff.y", "sum.u2")
    d.connect("sum.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


def continuous_at(block: FMUBlock, x_op, u_hold):
    block.initialize(0.0)
    try:
        block.set_state(x_op)
        return linearization.continuous_jacobians(block, 0.0, {"u": u_hold, "tau_d": np.zeros(4)})
    finally:
        block.terminate()


def test_directional_derivatives_give_the_exact_linearisation(robot_arm_fmu, point):
    params, u_hold, x_op, exact = point
    A, B, C, D, method = continuous_at(me_block(robot_arm_fmu), x_op, u_hold)
    assert method == "directional derivatives"  # FMI 2.0: scalars, providesDirectionalDerivative
    # the same CasADi expressions, generated to C: equal to rounding
    for ours, ref in ((A, exact.A), (B, exact.B), (C, exact.C), (D, exact.D)):
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_finite_differences_where_the_fmu_has_arrays(robot_arm_fmu3, point):
    params, u_hold, x_op, exact = point
    A, B, C, D, method = continuous_at(me_block(robot_arm_fmu3), x_op, u_hold)
    assert method == "finite differences"  # FMI 3.0 arrays: one reference for 4 values
    # central differences, step 1e-6: truncation O(d^2) and rounding eps |f| / d
    for ours, ref in ((A, exact.A), (B, exact.B), (C, exact.C), (D, exact.D)):
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_the_open_plant_matches_the_analytical_plant_block(robot_arm_fmu, point):
    params, u_hold, x_op, exact = point
    at = {"arm": x_op}
    d_fmu = open_plant(me_block(robot_arm_fmu), u_hold)
    d_arm = open_plant(ArmPlantBlock(parameters=params, q0=Q0), u_hold)
    ports = (["arm.u", "arm.tau_d"], ["arm.q", "arm.qd", "arm.i"])
    fmu, arm = d_fmu.linearize(*ports, at=at), d_arm.linearize(*ports, at=at)
    assert fmu.jacobians["arm"] == "directional derivatives, ZOH"
    assert fmu.state_labels == arm.state_labels[:8] + [f"arm_i_state[{j}]" for j in range(1, 5)]
    assert fmu.input_labels == arm.input_labels and fmu.output_labels == arm.output_labels
    np.testing.assert_array_equal(fmu.C, arm.C)
    np.testing.assert_array_equal(fmu.D, arm.D)
    # the FMU's block is the exact ZOH discretisation of the exact linearisation
    zoh = control.c2d(exact, H, "zoh")
    np.testing.assert_allclose(fmu.A, zoh.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fmu.B, zoh.B, rtol=1e-9, atol=1e-12 * np.abs(zoh.B).max())
    # against the CasADi Jacobian of the plant's Radau IIA step (entries of A and B): the
    # mechanical rows to the scheme's accuracy, R(z) = exp(z) + O(z^6); the electrical
    # rows differ by the L-stable scheme's R(z) ~ 1e-3 at z = h lambda_e ~ -2400
    mech = slice(0, 8)
    np.testing.assert_allclose(fmu.A[mech, mech], arm.A[mech, mech], rtol=0, atol=5e-4)
    np.testing.assert_allclose(fmu.B[mech], arm.B[mech], rtol=0, atol=5e-4 * np.abs(arm.B).max())
    # and, independently, the poles and the responses u -> q below 50 Hz
    ours, theirs = (np.sort(np.abs(np.linalg.eigvals(s.A))) for s in (fmu, arm))
    np.testing.assert_allclose(ours[4:], theirs[4:], rtol=5e-4)
    np.testing.assert_allclose(ours[6:], theirs[6:], rtol=1e-6)
    for f in (0.1, 1.0, 10.0, 50.0):
        z = np.exp(2j * np.pi * f * H)
        a, b = fmu(z)[:4, :4], arm(z)[:4, :4]
        np.testing.assert_allclose(a, b, rtol=2e-3, atol=1e-9 * np.abs(b).max())
    assert not d_fmu.blocks["arm"].instantiated  # terminated, as at the end of a run


def test_the_pid_loop_matches_the_loop_on_the_analytical_plant(robot_arm_fmu, point):
    params, u_hold, x_op, exact = point
    loops = [pid_loop(me_block(robot_arm_fmu), u_hold),
             pid_loop(ArmPlantBlock(parameters=params, q0=Q0), u_hold)]  # fmt: skip
    for at in ({"arm": x_op}, 0.02):  # a given state; the state of a run at t = 20 ms
        fmu, arm = (d.linearize(["arm.tau_d"], ["arm.q"], at=at) for d in loops)
        assert fmu.jacobians["ctl"] == arm.jacobians["ctl"] == "finite differences"
        ours = np.sort_complex(np.linalg.eigvals(fmu.A))
        theirs = np.sort_complex(np.linalg.eigvals(arm.A))
        slow = np.abs(theirs) > 0.01  # the electrical modes: ~1e-3 (Radau) against ~0 (ZOH)
        np.testing.assert_allclose(ours[np.abs(ours) > 0.01], theirs[slow], rtol=1e-3)
        assert np.all(np.abs(ours) < 1.0) and np.all(np.abs(theirs) < 1.0)
        # the disturbance response tau_d -> q at the loop's frequencies
        for f in (0.5, 5.0, 20.0):
            z = np.exp(2j * np.pi * f * H)
            np.testing.assert_allclose(fmu(z), arm(z), rtol=2e-3, atol=1e-6 * np.abs(arm(z)).max())


@pytest.mark.parametrize("fmu_state", [True, False], ids=["GetFMUstate", "states-and-inputs"])
def test_the_fmu_is_left_as_it_was_bit_for_bit(robot_arm_fmu, point, fmu_state):
    params, u_hold, x_op, exact = point
    blocks = [me_block(robot_arm_fmu), me_block(robot_arm_fmu)]
    # without canGetAndSetFMUstate the continuous states and the inputs are set back
    blocks[1].model_description.modelExchange.canGetAndSetFMUstate = fmu_state
    inputs = {"u": u_hold + 0.3, "tau_d": np.array([0.0, 1.0, 0.0, 0.0])}
    traces = []
    for linearised, block in enumerate(blocks):
        block.initialize(0.0)
        trace = []
        for k in range(40):
            t = k * H
            if linearised and k == 20:
                before = block.get_state()
                block.jacobians(t, H, {"u": u_hold, "tau_d": np.zeros(4)})
                np.testing.assert_array_equal(block.get_state(), before)
            block.step(t, H, inputs)
            trace.append(np.concatenate(list(block.outputs(t + H, None).values())))
        block.terminate()
        traces.append(np.array(trace))
    np.testing.assert_array_equal(traces[1], traces[0])


def test_a_co_simulation_fmu_is_refused_by_name(robot_arm_fmu, point):
    params, u_hold, x_op, exact = point
    d = open_plant(FMUBlock(robot_arm_fmu, parameters={"payload": 1.0}), u_hold)
    with pytest.raises(DiagramError) as info:
        d.linearize(["arm.u"], ["arm.q"])
    assert info.value.problems == [
        "linearize: block 'arm' (FMUBlock) is a Co-Simulation FMU: its states are inside the "
        "FMU and FMI has no call that sets them, so its step cannot be differentiated with "
        "respect to them (linearize supports Model Exchange FMUs, whose continuous states are "
        "set with SetContinuousStates); RobotArm4.fmu has a Model Exchange interface: use "
        "FMUBlock(..., interface='model-exchange')"
    ]
    block = me_block(robot_arm_fmu)
    block.initialize(0.0)
    with pytest.raises(FMUError, match=r"set_state takes 12 finite continuous states, got 3"):
        block.set_state([0.0, 1.0, 2.0])
    block.terminate()
