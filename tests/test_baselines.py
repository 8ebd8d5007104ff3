"""The model-based baselines ``computed-torque`` and ``lqr-i`` against independent values.

Computed torque with the exact model follows the PD's designed second-order response; its
command is the inverse dynamics recomputed here from the model's matrices; LQR-I's gains
solve the discrete Riccati equation (scipy, on matrices built here) and its integrator
removes the offset of a payload the model does not know; both run in diagram files and as
controller FMUs with the samples of the Python block; bad settings are refused by name.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from nnpid_cosim.controllers import (
    LQRI,
    NMPC,
    ComputedTorque,
    controller_law,
    has_control_law,
    make_controller,
)
from nnpid_cosim.controllers.computed_torque import bandwidth_rule, designed_step_command
from nnpid_cosim.controllers.settings import BASELINE_RULE_SETTINGS
from nnpid_cosim.experiments.scenarios import build_diagram, run_scenario
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters, ArmPlant
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.linear import linearize

TS = 1e-3
BASELINES = ("computed-torque", "lqr-i")


def _step_response(ctrl, r, steps):
    plant = ArmPlant(ArmParameters(), h=TS)
    x = plant.initial_state(Q0_HANGING)
    q = np.empty((steps, 4))
    for k in range(steps):
        x = plant.step(x, ctrl.step_control(r, x[:4]), np.zeros(4))
        q[k] = x[:4]
    return q


def test_computed_torque_with_the_exact_model_follows_the_designed_second_order_response():
    """A 5 deg step on every joint, no saturation, the unfiltered difference (T_f = 0):
    q(t) = r - dq (1 + w t) e^{-w t}. Measured: at most 0.012 deg from it (w = 8 rad/s).
    The tolerance, 0.03 deg (0.6 % of the step), bounds what the 1 ms sampling leaves:
    the difference quotient is exact only for a constant velocity, an O(w Ts) = 0.8 %
    relative error of the velocity. Without the lag compensation of the drive terms the
    deviation was 0.62 deg, so the test separates the law from a plain CT law."""
    wn, r = 8.0, Q0_HANGING + np.radians(5.0)
    q = _step_response(ComputedTorque(omega_n=wn, velocity_filter=0.0), r, 2000)
    t = np.arange(1, 2001)[:, None] * TS
    designed = r - (r - Q0_HANGING) * (1 + wn * t) * np.exp(-wn * t)
    assert np.degrees(np.abs(q - designed)).max() < 0.03


def test_computed_torque_command_is_the_inverse_dynamics_of_its_model():
    rng = np.random.default_rng(5)
    model = ArmParameters(payload=0.7)
    ctrl = ComputedTorque(omega_n=[5.0, 6.0, 7.0, 8.0], zeta=0.8, model=model,
                          velocity_filter=0.0, u_max=1e6, backend="casadi")  # fmt: skip
    arm, p = shared_model(), model.to_vector()
    k, res, b_m = (float(v) for v in arm.motor_constants(p))
    for _ in range(5):
        y, r = (Q_REF + rng.uniform(-0.5, 0.5, 4) for _ in range(2))
        y_prev = y + rng.uniform(-2e-3, 2e-3, 4)  # up to 2 rad/s
        ctrl.state = {"y_prev": y_prev, "qd_est": np.zeros(4), "started": np.ones(1)}
        u = ctrl.step_control(r, y)
        qd = (y - y_prev) / TS
        acc = ctrl.omega_n**2 * (r - y) - 2 * 0.8 * ctrl.omega_n * qd
        tau = (np.asarray(arm.mass_matrix(y, p)) @ acc
               + np.asarray(arm.coriolis(y, qd, p)).reshape(-1)
               + np.asarray(arm.gravity_torque(y, p)).reshape(-1))  # fmt: skip
        qd_hold = qd + TS * acc
        expected = 5 / 6 * (res / (100 * k) * (tau + 1e4 * b_m * qd_hold) + 100 * k * qd_hold)
        np.testing.assert_allclose(u, expected, rtol=1e-10)
        np.testing.assert_allclose([ctrl.diagnostics[f"tau[{j}]"] for j in (1, 2, 3, 4)], tau)


def test_the_rule_bandwidth_is_the_rule_and_needs_the_full_command():
    wn = bandwidth_rule()
    assert BASELINE_RULE_SETTINGS["computed-torque"]["omega_n"] == pytest.approx(wn, abs=1e-3)
    assert np.abs(designed_step_command(wn)).max() == pytest.approx(5.0, abs=0.01)
    assert np.abs(designed_step_command(1.1 * wn)).max() > 5.0


def _riccati_gain(model, ts, weights, u_max):
    """K from scipy's DARE on the ZOH discretisation of the quasi-static linearisation."""
    lin = linearize(model, Q_REF, model="quasi-static")
    a, b = np.asarray(lin.A), np.asarray(lin.B)[:, :4]
    big = scipy.linalg.expm(np.block([[a, b], [np.zeros((4, 12))]]) * ts)
    a_d, b_d = big[:8, :8], big[:8, 8:]
    a_a = np.block([[a_d, np.zeros((8, 4))], [ts * np.eye(4), np.zeros((4, 4)), np.eye(4)]])
    b_a = np.vstack([b_d, np.zeros((4, 4))])
    q, r = np.diag(np.repeat(weights, 4)), np.eye(4) / u_max**2
    p = scipy.linalg.solve_discrete_are(a_a, b_a, q, r)
    return np.linalg.solve(r + b_a.T @ p @ b_a, b_a.T @ p @ a_a), a_a, b_a


def test_lqr_i_gains_solve_the_discrete_riccati_equation_and_stabilise_the_model():
    ctrl = LQRI(angle_tolerance=0.05, velocity_tolerance=2.0, integral_tolerance=0.01)
    gain, a_a, b_a = _riccati_gain(ArmParameters(), TS, [1 / 0.05**2, 1 / 2.0**2, 1e4], 5.0)
    np.testing.assert_allclose(ctrl.gain, gain, rtol=1e-6, atol=1e-6)
    assert np.abs(np.linalg.eigvals(a_a - b_a @ gain)).max() < 1.0
    law = controller_law("lqr-i", angle_tolerance=0.05, velocity_tolerance=2.0,
                         integral_tolerance=0.01)  # fmt: skip
    values = {q.name: q.value for q in law.parameters}
    for j in range(4):
        for i in range(4):
            assert values[f"K_z{i + 1}[{j + 1}]"] == pytest.approx(gain[j, 8 + i], rel=1e-6)
    np.testing.assert_allclose(
        [values[f"u_op[{j}]"] for j in (1, 2, 3, 4)],
        shared_model().holding_command(Q_REF, ArmParameters()),
    )


def test_lqr_i_integrator_removes_the_offset_of_an_unmodelled_payload():
    """Max load (2 kg) on the nominal model: the integral brings every joint within 0.01 deg
    by 5 s; without integral action (a huge integral tolerance) joint 2 is held off by more
    than 0.5 deg."""
    run = run_scenario("max-load", "lqr-i")
    assert not run.diverged and np.all(np.abs(run.u) <= 5.0)
    assert np.degrees(np.abs(run.q[-1] - Q_REF)).max() < 0.01
    pd_only = run_scenario("max-load", LQRI(integral_tolerance=1e6))
    assert np.degrees(np.abs(pd_only.q[-1] - Q_REF)).max() > 0.5


@pytest.mark.parametrize("name", [*BASELINES, "nmpc"])
def test_diagram_file_round_trip_runs_the_same_loop(name, tmp_path):
    from nnpid_cosim.files.diagram_file import load_diagram

    diagram = build_diagram("disturbance", name)
    path = diagram.to_toml(tmp_path / "loop.toml", t_end=0.3)
    text = path.read_text()
    assert 'type = "Controller"' in text and f'name = "{name}"' in text
    loaded = load_diagram(path).diagram
    assert type(loaded.blocks["controller"]) is type(diagram.blocks["controller"])
    a = diagram.run(0.3, record=["plant.q"])
    b = loaded.run(0.3, record=["plant.q"])
    np.testing.assert_array_equal(a["plant.q"], b["plant.q"])


@pytest.mark.parametrize("name", BASELINES)
def test_controller_fmu_samples_equal_the_block(name, controller_fmu, tmp_path):
    from fmpy.validation import validate_fmu
    from test_controller_fmu import R, Slave, plant_like

    path = controller_fmu(name)
    assert validate_fmu(str(path)) == []
    slave = Slave(path, tmp_path).start()
    assert slave.model_description.modelVariables  # the law's settings are parameters
    names = {v.name for v in slave.model_description.modelVariables}
    assert {"qd_est[1]", "velocity_filter", "u_max"} <= names
    block = make_controller(name, backend="casadi")  # the law in the virtual machine
    for k in range(200):
        y = plant_like(k)
        slave.set_inputs(R, y)
        np.testing.assert_allclose(slave.u(), block.step_control(R, y), rtol=0, atol=1e-9)
        slave.fmu.doStep(k * TS, TS)
    slave.fmu.freeInstance()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: ComputedTorque(omega_n=-1.0), "omega_n must be > 0"),
        (lambda: ComputedTorque(zeta=[1.0, 1.0]), "zeta must be > 0, a scalar or 4"),
        (lambda: ComputedTorque(model={"payload": 1.0}), "model must be an ArmParameters"),
        (
            lambda: ComputedTorque(velocity_filter=-1e-3),
            "velocity_filter must be a time constant >= 0 s",
        ),
        (lambda: LQRI(angle_tolerance=0.0), "angle_tolerance must be > 0 rad"),
        (lambda: LQRI(integral_tolerance=float("nan")), "integral_tolerance must be > 0"),
        (lambda: LQRI(q_op=[0.0, 1.0]), "q_op must be 4 finite angles"),
    ],
)
def test_bad_settings_are_refused_by_name(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# ---------------------------------------------------------------------------------------
# nmpc
# ---------------------------------------------------------------------------------------


def test_nmpc_respects_the_bound_and_reaches_the_target_despite_an_unmodelled_payload():
    """Max load (2 kg) on the nominal model: the commands stay within +-5 V and reach the
    bound (the constraint is active), and the input-disturbance estimate leaves every joint
    within 0.05 deg of q_ref at 4 s. Measured: 0.000 deg, overshoot up to 2.2 deg."""
    run = run_scenario("max-load", "nmpc", t_end=4.0)
    assert not run.diverged and not run.failed, run.error
    assert np.abs(run.u).max() <= 5.0 and np.isclose(np.abs(run.u).max(), 5.0)
    assert np.degrees(np.abs(run.q[-1] - Q_REF)).max() < 0.05
    assert run.controller_block.state["failures"][0] == 0
    # the command is held over each 20 ms decision period
    assert np.array_equal(run.u[1:20], np.repeat(run.u[1:2], 19, axis=0))


def test_nmpc_prediction_model_follows_the_plant():
    """The implicit-Euler prediction F over 15 periods (0.3 s) of a constant 2 V on every
    joint against the Radau plant: within 1 deg (the 5 ms first-order steps), and the plant
    moved by more than 20 deg. F's chained Jacobians equal central differences."""
    from nnpid_cosim.controllers.laws.nmpc_law import _prediction_functions

    step, _ = _prediction_functions(4, 0.02)
    pm = ArmParameters().to_vector()
    plant = ArmPlant(ArmParameters(), h=TS)
    x = plant.initial_state(Q0_HANGING)
    pred = np.concatenate([Q0_HANGING, np.zeros(4)])
    u = np.full(4, 2.0)
    for _ in range(15):
        pred = np.array(step(pred, u, pm)[0]).ravel()
        for _ in range(20):
            x = plant.step(x, u, np.zeros(4))
    assert np.degrees(np.abs(pred[:4] - x[:4])).max() < 1.0
    assert np.degrees(np.abs(x[:4] - Q0_HANGING)).min() > 20.0
    _, a, b = (np.array(v) for v in step(pred, u, pm))
    eps = 1e-6
    for j in range(8):
        dx = np.zeros(8)
        dx[j] = eps
        diff = np.array(step(pred + dx, u, pm)[0]) - np.array(step(pred - dx, u, pm)[0])
        np.testing.assert_allclose(a[:, j], diff.ravel() / (2 * eps), rtol=1e-5, atol=1e-7)
    for j in range(4):
        du = np.zeros(4)
        du[j] = eps
        diff = np.array(step(pred, u + du, pm)[0]) - np.array(step(pred, u - du, pm)[0])
        np.testing.assert_allclose(b[:, j], diff.ravel() / (2 * eps), rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("settings", [{}, {"decision_period": 0.01, "max_iterations": 3,
                                          "model": ArmParameters(payload=1.0)}])  # fmt: skip
def test_nmpc_law_equals_its_numpy_oracle(settings):
    """The CasADi law (compiled) against the numpy oracle of tests/reference/nmpc.py over
    300 samples of a measured trajectory towards a far target (commands at the bound) and
    back: the commands to 1e-9 V, the disturbance estimate to 1e-9 V, no failed QP."""
    from reference.nmpc import ReferenceNMPC

    block = NMPC(**settings)
    oracle = ReferenceNMPC(block)
    r = Q0_HANGING + np.radians([40.0, -25.0, 50.0, 20.0])
    commands = []
    for k in range(300):
        y = Q0_HANGING + (r - Q0_HANGING) * (1 - np.exp(-k / 120.0)) + 0.01 * np.sin(k / 7.0)
        u = block.step_control(r, y)
        np.testing.assert_allclose(u, oracle.step_control(r, y), rtol=0, atol=1e-9, err_msg=k)
        commands.append(u)
    np.testing.assert_allclose(block.state["d_est"], oracle.state["d_est"], rtol=0, atol=1e-9)
    assert oracle.state["failures"] == 0 and block.state["failures"][0] == 0
    assert np.isclose(np.abs(commands).max(), 5.0)  # the bound is active
    assert block.state["count"][0] == 300


def test_nmpc_instances_share_one_compiled_law_and_step_on_their_own():
    """Every NMPC of one structure runs the same compiled library (the assumed model is a
    parameter of the law, not its structure) with buffers of its own: two blocks stepped in
    turn give each the commands it gives alone; another assumed payload other commands."""
    first, heavy = NMPC(), NMPC(model=ArmParameters(payload=1.0))
    assert first._runner.library_path == heavy._runner.library_path is not None
    y = Q0_HANGING
    r = y + np.radians([2.0, -1.0, 1.5, 0.5])  # small errors: commands inside the bound
    solo = NMPC(decision_period=TS)  # a decision at every sample
    alone = [solo.step_control(r, y + 0.001 * k) for k in range(3)]
    a, b = NMPC(decision_period=TS), NMPC(decision_period=TS)
    together = []
    for k in range(3):
        together.append(a.step_control(r, y + 0.001 * k))
        b.step_control(y, y - 0.002 * k)  # another block of the same model in between
    assert np.all(np.abs(np.array(alone)) < 4.9) and len({tuple(u) for u in alone}) == 3
    np.testing.assert_array_equal(np.array(together), np.array(alone))
    other = NMPC(decision_period=TS, model=ArmParameters(payload=1.0)).step_control(r, y)
    assert np.abs(other - alone[0]).max() > 1e-3  # measured 8.9e-3 V


def test_a_failed_nmpc_iteration_keeps_its_moves():
    """An iteration whose QP step is not finite (a NaN state) reports failure and leaves
    the moves as they were; a solvable one meets the QP's optimality conditions."""
    from nnpid_cosim.controllers.laws.nmpc_law import _iteration_functions, _prediction_functions

    step, _ = _prediction_functions(4, 0.02)
    iterate, _ = _iteration_functions((1, 1, 2, 3, 4, 4), step)
    moves = np.linspace(-1.0, 1.0, 24)
    pm, prm = ArmParameters().to_vector(), [5.0, 0.0872664626, 3.16]
    args = (Q0_HANGING, np.zeros(4), np.zeros(4), pm, prm)
    bad = iterate(moves, np.full(8, np.nan), *args)
    np.testing.assert_array_equal(np.array(bad[0]).ravel(), moves)
    assert float(bad[1]) == 0.0
    x0 = np.concatenate([Q0_HANGING, np.zeros(4)])
    good = iterate(moves, x0, Q0_HANGING + 0.5, *args[1:])
    assert float(good[1]) == 1.0 and np.abs(np.array(good[0]).ravel()).max() <= 5.0
    assert not np.array_equal(np.array(good[0]).ravel(), moves)


def test_nmpc_has_a_law_and_the_accelerated_mode_but_no_fmu(capsys):
    """NMPC's law is a CasADi function like every other controller's: the accelerated loop
    gives the master's run bit for bit; ``build-fmu`` refuses it with the reason."""
    from nnpid_cosim.cli import main
    from nnpid_cosim.controllers import has_fmu

    law = controller_law("nmpc")
    assert has_control_law("nmpc") and "failures[1]" in law.diagnostics
    assert not has_fmu("nmpc") and has_fmu("lqr-i")
    assert main(["build-fmu", "--controller", "nmpc"]) == 2
    err = capsys.readouterr().err
    assert "--controller nmpc: it has no controller FMU (its law solves QPs" in err
    assert "exportable: pid," in err and "Traceback" not in err
    fast = run_scenario("disturbance", "nmpc", t_end=0.5, mode="accelerated")
    slow = run_scenario("disturbance", "nmpc", t_end=0.5, mode="normal")
    assert fast.signals.mode == "accelerated"
    np.testing.assert_array_equal(fast.q, slow.q)
    np.testing.assert_array_equal(fast.u, slow.u)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"decision_period": 0.0025}, "decision_period = 0.0025 s must be a whole multiple"),
        ({"horizon": 0}, "horizon must be an int > 0"),
        (
            {"blocks": (1, 2)},
            "blocks must be whole numbers >= 1 of decision periods that add up to horizon = 15",
        ),
        ({"angle_tolerance": -1.0}, "angle_tolerance must be a number > 0 rad"),
        ({"model": 2.0}, "model must be an ArmParameters"),
    ],
)
def test_bad_nmpc_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NMPC(**kwargs)


def test_lqr_i_runs_accelerated_with_the_samples_of_the_master():
    """The MIMO law in the accelerated mode's fused C loop (compiled once per structure,
    cached on disk) gives the Python master's trajectory exactly."""
    fast = run_scenario("disturbance", "lqr-i", t_end=3.0, mode="accelerated")
    slow = run_scenario("disturbance", "lqr-i", t_end=3.0)
    np.testing.assert_array_equal(fast.q, slow.q)
    np.testing.assert_array_equal(fast.u, slow.u)
