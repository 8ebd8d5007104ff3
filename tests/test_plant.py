"""Tests of the benchmark plant: motor, parameters, Lagrangian arm, stepping, linear models."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nnpid_cosim.plants import (
    PARAMETER_NAMES,
    PARAMETER_TABLE,
    Q0_HANGING,
    Q_REF,
    ArmModel,
    ArmParameters,
    ArmPlant,
    NewtonConvergenceError,
    NonFiniteInputError,
    motor_constants,
    motor_figures,
)
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.linear import joint_state_space, joint_transfer_function, linearize

# ----------------------------------------------------------------------------- motor


def test_motor_constants_have_the_documented_values():
    m = motor_constants(6.0, 316.0, 0.402, 0.008, 0.12e-6, 1e-6)
    assert m.torque_constant == pytest.approx(0.018980, abs=5e-7)
    assert m.resistance == pytest.approx(0.28329, abs=5e-6)
    assert m.viscous_friction == pytest.approx(4.805e-7, rel=1e-3)
    assert m.electrical_time_constant == pytest.approx(0.42e-6, rel=1e-2)


def test_derived_motor_reproduces_the_papers_five_figures():
    m = motor_constants(6.0, 316.0, 0.402, 0.008, 0.12e-6, 1e-6)
    figures = motor_figures(m, 6.0)
    assert figures["no_load_speed"] == pytest.approx(316.0, rel=1e-12)
    assert figures["stall_torque"] == pytest.approx(0.402, rel=1e-12)
    assert figures["no_load_current"] == pytest.approx(0.008, rel=1e-12)
    assert figures["inductance"] == 0.12e-6
    assert figures["supply_voltage"] == 6.0


def test_motor_figures_from_a_simulated_motor():
    """Independent check: simulate the motor ODE to steady state at 6 V with no load."""
    m = motor_constants(6.0, 316.0, 0.402, 0.008, 0.12e-6, 1e-6)
    k, r, b, L, j = (m.torque_constant, m.resistance, m.viscous_friction, m.inductance, 1e-6)

    def rhs(t, y):
        w, i = y
        return [(k * i - b * w) / j, (6.0 - r * i - k * w) / L]

    sol = solve_ivp(rhs, (0, 2.0), [0.0, 0.0], method="Radau", rtol=1e-10, atol=1e-12)
    w_end, i_end = sol.y[:, -1]
    assert w_end == pytest.approx(316.0, rel=1e-6)
    assert i_end == pytest.approx(0.008, rel=1e-5)
    # stall: the shaft held, the current settles at V/R and the torque is k V / R
    assert k * 6.0 / r == pytest.approx(0.402, rel=1e-12)


# ----------------------------------------------------------------------------- parameters


def test_defaults_match_the_parameter_table():
    params = ArmParameters()
    for spec in PARAMETER_TABLE:
        assert getattr(params, spec.name) == spec.default
    assert params.to_vector().shape == (len(PARAMETER_NAMES),)
    assert ArmParameters.from_vector(params.to_vector()) == params


@pytest.mark.parametrize(
    "field, value",
    [("upper_arm_mass", -0.1), ("forearm_length", -1.0), ("gear_ratio", -100.0),
     ("gear_ratio", 0.0), ("payload", -2.0), ("payload", float("nan")), ("wrist_mass", "heavy")],
)  # fmt: skip
def test_invalid_parameters_name_the_field_and_the_range(field, value):
    with pytest.raises(ValueError) as info:
        ArmParameters(**{field: value})
    message = str(info.value)
    assert field in message
    spec = next(s for s in PARAMETER_TABLE if s.name == field)
    assert spec.range_text() in message


def test_replace_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown plant parameter.*'masss'.*accepted"):
        ArmParameters().replace(masss=1.0)
    assert ArmParameters().replace(payload=2.0).payload == 2.0


# ----------------------------------------------------------------------------- mechanics


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return shared_model()


def test_mass_matrix_is_symmetric_positive_definite(model):
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 4)
        params = ArmParameters(payload=float(rng.uniform(0, 5)))
        mass = np.asarray(model.mass_matrix(q, params.to_vector()))
        assert np.allclose(mass, mass.T, atol=1e-15)
        assert np.linalg.eigvalsh(mass).min() > 0
        # the reflected rotor inertia alone bounds it from below
        assert np.linalg.eigvalsh(mass).min() >= 100**2 * 1e-6 - 1e-12


def _hand_gravity(q, payload):
    """G = dV/dq by hand, V = g * sum(m z): rods at mid-length, payload at the tip."""
    g, l2, l3, l4, m2, m3, m4 = 9.81, 0.25, 0.25, 0.10, 0.40, 0.30, 0.10
    c2 = math.cos(q[1])
    c23 = math.cos(q[1] + q[2])
    c234 = math.cos(q[1] + q[2] + q[3])
    g2 = g * (m2 * l2 / 2 * c2 + m3 * (l2 * c2 + l3 / 2 * c23)
              + m4 * (l2 * c2 + l3 * c23 + l4 / 2 * c234)
              + payload * (l2 * c2 + l3 * c23 + l4 * c234))  # fmt: skip
    g3 = g * (
        m3 * l3 / 2 * c23 + m4 * (l3 * c23 + l4 / 2 * c234) + payload * (l3 * c23 + l4 * c234)
    )
    g4 = g * (m4 / 2 + payload) * l4 * c234
    return np.array([0.0, g2, g3, g4])


@pytest.mark.parametrize(
    "q, payload, expected",
    [
        # arm horizontal: G2 = 9.81*(0.4*0.125 + 0.3*0.375 + 0.1*0.55) = 9.81*0.2175
        #                 G3 = 9.81*(0.3*0.125 + 0.1*0.30) = 9.81*0.0675; G4 = 9.81*0.1*0.05
        ([0, 0, 0, 0], 0.0, [0, 2.133675, 0.662175, 0.04905]),
        # the 2 kg payload adds 9.81*2*(0.6, 0.35, 0.10) = (11.772, 6.867, 1.962)
        ([0, 0, 0, 0], 2.0, [0, 13.905675, 7.529175, 2.01105]),
        # upper arm horizontal, forearm and wrist vertical: only the upper arm's lever counts,
        # G2 = 9.81*(0.4*0.125 + 0.3*0.25 + 0.1*0.25) = 9.81*0.15
        ([0.7, 0, math.pi / 2, 0], 0.0, [0, 1.4715, 0, 0]),
        # pointing straight up or hanging straight down: no holding torque
        ([1.0, math.pi / 2, 0, 0], 2.0, [0, 0, 0, 0]),
        (list(Q0_HANGING), 0.0, [0, 0, 0, 0]),
    ],
)
def test_static_gravity_torques_match_hand_calculation(model, q, payload, expected):
    params = ArmParameters(payload=payload)
    gravity = np.asarray(model.gravity_torque(q, params.to_vector())).reshape(-1)
    assert np.allclose(gravity, expected, atol=1e-12)
    assert np.allclose(gravity, _hand_gravity(q, payload), atol=1e-12)


def test_gravity_at_random_poses_matches_hand_formula(model):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-3, 3, 4)
        payload = float(rng.uniform(0, 3))
        gravity = np.asarray(model.gravity_torque(q, ArmParameters(payload=payload).to_vector()))
        assert np.allclose(gravity.reshape(-1), _hand_gravity(q, payload), atol=1e-12)


def test_energy_is_conserved_without_motors_friction_and_inputs(model):
    params = ArmParameters(payload=1.0)
    p = params.to_vector()

    def rhs(t, y):
        q, qd = y[:4], y[4:]
        mass = np.asarray(model.mass_matrix(q, p))
        force = -np.asarray(model.coriolis(q, qd, p)).reshape(-1)
        force -= np.asarray(model.gravity_torque(q, p)).reshape(-1)
        return np.concatenate([qd, np.linalg.solve(mass, force)])

    y0 = np.array([0.0, 0.3, -0.5, 0.8, 2.0, 1.0, -1.5, 3.0])
    sol = solve_ivp(rhs, (0, 2.0), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    times = np.linspace(0, 2.0, 401)
    energy, kinetic = [], []
    for y in sol.sol(times).T:
        t_kin, v_pot = (float(v) for v in model.energy(y[:4], y[4:], p))
        energy.append(t_kin + v_pot)
        kinetic.append(t_kin)
    energy = np.array(energy)
    # the swing exchanges kinetic and potential energy (so the test can fail) ...
    assert np.ptp(kinetic) > 0.1 * max(kinetic)
    # ... and the total is conserved: drift relative to the kinetic-energy scale
    assert np.abs(energy - energy[0]).max() / max(kinetic) < 1e-6


# ----------------------------------------------------------------------------- stepping


def _input_sequence(t: float) -> np.ndarray:
    """1 s open-loop sequence that reverses the voltage twice (V)."""
    pattern = np.array([3.0, 5.0, -4.0, 2.0])
    return pattern * (1.0 if t < 0.3 else (-1.0 if t < 0.7 else 0.5))


@pytest.fixture(scope="module")
def radau_reference(model):
    """Full model integrated by scipy's Radau (rtol 1e-10) with the inputs held per segment."""
    import casadi as ca

    params = ArmParameters(payload=2.0)
    p = params.to_vector()
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 4)
    f = model.rhs(x, u, np.zeros(4), p)
    rhs = ca.Function("f", [x, u], [f, ca.jacobian(f, x)])
    x0 = np.concatenate([Q0_HANGING, np.zeros(8)])
    times = np.round(np.arange(0, 1001) * 1e-3, 12)
    states = [x0]
    for start, end in ((0.0, 0.3), (0.3, 0.7), (0.7, 1.0)):
        u_seg = _input_sequence(start + 1e-9)
        t_eval = times[(times > start + 1e-12) & (times <= end + 1e-12)]
        sol = solve_ivp(
            lambda t, y, us=u_seg: np.asarray(rhs(y, us)[0]).ravel(),
            (start, end), states[-1], method="Radau", rtol=1e-10, atol=1e-12,
            jac=lambda t, y, us=u_seg: np.asarray(rhs(y, us)[1]), t_eval=t_eval,
        )  # fmt: skip
        assert sol.success
        states.extend(sol.y.T)
    return params, times, np.array(states)


def _run(plant: ArmPlant, n_steps: int) -> np.ndarray:
    x = plant.initial_state(Q0_HANGING)
    out = [x]
    for k in range(n_steps):
        x = plant.step(x, _input_sequence(k * plant.h), np.zeros(4))
        assert plant.last_residual < 1e-9
        out.append(x)
    return np.array(out)


def test_radau_step_matches_scipy_radau_reference(radau_reference):
    params, times, ref = radau_reference
    states = _run(ArmPlant(params, scheme="radau5", h=1e-3), 1000)
    # stated tolerance at 1 substep: 1e-6 rad on the angles (measured 2.4e-7 rad) and
    # 1e-3 rad/s on the rates: right after a voltage jump the current's 0.4 us initial layer
    # inside the step costs up to 2.9e-4 rad/s, halving every step after
    assert np.abs(states[:, :4] - ref[:, :4]).max() < 1e-6
    assert np.abs(states[:, 4:8] - ref[:, 4:8]).max() < 1e-3
    assert np.abs(states[-100:, 4:8] - ref[-100:, 4:8]).max() < 1e-6
    # the current: after a jump the L-stable scheme leaves a one-step error of R(-hR/L) times
    # the jump (measured 0.054 A at 1 substep)
    assert np.abs(states[:, 8:] - ref[:, 8:]).max() < 0.1
    # 5 substeps: measured 8e-11 rad, 1.0e-7 rad/s, 6.8e-7 A
    fine = _run(ArmPlant(params, scheme="radau5", h=1e-3, substeps=5), 1000)
    assert np.abs(fine[:, :4] - ref[:, :4]).max() < 1e-9
    assert np.abs(fine[:, 4:8] - ref[:, 4:8]).max() < 1e-6
    assert np.abs(fine[:, 8:] - ref[:, 8:]).max() < 1e-5


def test_quasi_static_step_error_is_within_its_bound(radau_reference):
    params, times, ref = radau_reference
    states = _run(ArmPlant(params, scheme="quasi-static", h=1e-3, substeps=5), 1000)
    assert np.abs(states[:, :4] - ref[:, :4]).max() < 1e-5
    # away from the voltage jumps the current equals (V_a - kN qd)/R to eps*(kN/R)*max|qdd|
    settled = np.r_[50:300, 350:700, 750:1001]
    assert np.abs(states[settled, 8:] - ref[settled, 8:]).max() < 1e-2


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_radau_step_is_stable_from_a_tenth_of_a_millisecond_to_ten(radau_reference, h):
    params, times, ref = radau_reference
    # the simplified Newton converges linearly: 3 iterations reach 1e-17 rad/s at 1 ms but
    # only 4e-3 at 10 ms, where 8 do (2e-9); stability is the scheme's (L-stable) either way
    iterations = 8 if h > 2e-3 else 3
    backend = "casadi" if h > 2e-3 else "auto"
    plant = ArmPlant(params, scheme="radau5", h=h, newton_iterations=iterations, backend=backend)
    x = plant.initial_state(Q0_HANGING)
    n = round(1.0 / h)
    for k in range(n):
        x = plant.step(x, _input_sequence(k * h + 1e-12), np.zeros(4))
        assert np.all(np.isfinite(x))
    # stable and still accurate at 100x the stiff mode's time constant ... and beyond
    assert np.abs(x[:4] - ref[-1, :4]).max() < 1e-3
    assert np.abs(x[8:] - ref[-1, 8:]).max() < 0.5


def test_a_step_too_long_for_the_newton_iterations_is_refused():
    plant = ArmPlant(ArmParameters(payload=2.0), h=1e-2, backend="casadi")
    x = plant.initial_state(Q0_HANGING)
    with pytest.raises(NewtonConvergenceError, match="did not converge.*more substeps"):
        for k in range(100):
            x = plant.step(x, _input_sequence(k * 1e-2 + 1e-12), np.zeros(4))
    assert np.all(np.isfinite(x))


def test_plant_rejects_non_finite_inputs():
    plant = ArmPlant()
    x = plant.initial_state()
    with pytest.raises(NonFiniteInputError, match="u is not finite"):
        plant.step(x, np.array([0, np.nan, 0, 0]), np.zeros(4))
    with pytest.raises(ValueError, match="u must have 4 entries"):
        plant.step(x, np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="unknown stepping scheme 'euler'; accepted: radau5"):
        ArmPlant(scheme="euler")


# ----------------------------------------------------------------------------- linear models


def test_linearize_agrees_with_central_finite_differences(model):
    params = ArmParameters(payload=2.0)
    p = params.to_vector()
    q_op = np.array([0.3, -0.4, 0.9, 0.2])
    qd_op = np.array([0.5, -0.2, 0.1, 0.3])
    u_op = np.array([0.5, 1.0, -0.5, 0.2])
    sys = linearize(params, q_op, qd_op=qd_op, u_op=u_op)
    i_op = np.asarray(model.quasi_static_current(qd_op, u_op, p)).ravel()
    x_op = np.concatenate([q_op, qd_op, i_op])

    def f(x, u):
        return np.asarray(model.rhs(x, u[:4], u[4:], p)).ravel()

    w_op = np.concatenate([u_op, np.zeros(4)])
    a_fd = np.zeros((12, 12))
    for j in range(12):
        step = 1e-6 * max(1.0, abs(x_op[j]))
        e = np.zeros(12)
        e[j] = step
        a_fd[:, j] = (f(x_op + e, w_op) - f(x_op - e, w_op)) / (2 * step)
    b_fd = np.zeros((12, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = 1e-6
        b_fd[:, j] = (f(x_op, w_op + e) - f(x_op, w_op - e)) / 2e-6
    scale_a = np.abs(sys.A).max(axis=1, keepdims=True)
    scale_b = np.abs(sys.B).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(sys.A - a_fd) <= 1e-6 * scale_a + 1e-8)
    assert np.all(np.abs(sys.B - b_fd) <= 1e-6 * scale_b + 1e-8)
    assert sys.state_labels[:2] == ["q[1]", "q[2]"]
    assert sys.input_labels[4] == "tau_d[1]"
    assert sys.output_labels[-1] == "i[4]"


def test_linear_and_nonlinear_models_agree_for_small_motions(model):
    params = ArmParameters()
    p = params.to_vector()
    u_op = model.holding_command(Q_REF, params)
    sys = linearize(params, Q_REF, model="full")
    h = 1e-3
    dsys = control.c2d(sys, h, "zoh")
    du = np.array([0.02, -0.03, 0.02, 0.01])
    plant = ArmPlant(params, h=h)
    i_op = np.asarray(model.quasi_static_current(np.zeros(4), u_op, p)).ravel()
    x = np.concatenate([Q_REF, np.zeros(4), i_op])
    dx = np.zeros(12)
    worst, scale = 0.0, 0.0
    for _ in range(300):
        x = plant.step(x, u_op + du, np.zeros(4))
        dx = dsys.A @ dx + dsys.B @ np.concatenate([du, np.zeros(4)])
        nonlinear = x[:4] - Q_REF
        worst = max(worst, np.abs(nonlinear - dx[:4]).max())
        scale = max(scale, np.abs(nonlinear).max())
    assert scale > 1e-3  # the input moved the arm
    assert worst < 0.02 * scale


def test_joint_model_equals_the_linearised_arm_for_the_base_joint(model):
    """At rest the yaw joint decouples: its block of the 12-state model is the joint model."""
    params = ArmParameters(payload=2.0)
    full = linearize(params, Q_REF)
    idx = [0, 4, 8]
    block = control.ss(full.A[np.ix_(idx, idx)], full.B[np.ix_(idx, [0])], np.eye(3)[[0]], [[0]])
    joint = joint_state_space(params, joint=1, q=Q_REF)
    assert np.allclose(np.sort(block.poles()), np.sort(joint.poles()), rtol=1e-9)
    w = np.logspace(0, 4, 20)
    assert np.allclose(block(1j * w), joint[0, 0](1j * w), rtol=1e-9)


def test_joint_transfer_function_matches_state_space():
    params = ArmParameters()
    for inductance in (True, False):
        tf = joint_transfer_function(params, joint=2, include_inductance=inductance)
        ss = joint_state_space(params, joint=2, include_inductance=inductance)
        w = np.logspace(-1, 4, 30)
        resp_tf = tf(1j * w)
        resp_ss = ss[0, 0](1j * w)
        assert np.allclose(resp_tf, resp_ss, rtol=1e-9)
        assert tf.input_labels == ["u[2]"]


def test_compiled_backend_equals_the_casadi_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("NNPID_COSIM_CACHE", str(tmp_path))
    params = ArmParameters(payload=1.0)
    compiled = ArmPlant(params, backend="compiled")
    virtual = ArmPlant(params, backend="casadi")
    assert compiled.backend == "compiled" and virtual.backend == "casadi"
    assert list(tmp_path.glob("arm_radau_substep_*.so"))
    x_c = x_v = compiled.initial_state()
    for k in range(200):
        u = _input_sequence(k * 5e-3)
        x_c = compiled.step(x_c, u, np.full(4, 0.5))
        x_v = virtual.step(x_v, u, np.full(4, 0.5))
    assert np.abs(x_c - x_v).max() <= 1e-9 * max(1.0, np.abs(x_v).max())
    with pytest.raises(ValueError, match="unknown backend 'gpu'; accepted: auto, compiled"):
        ArmPlant(backend="gpu")


def test_plants_stepping_in_turn_or_in_threads_do_not_share_buffers():
    import threading

    def run(payload, steps=300):
        plant = ArmPlant(ArmParameters(payload=payload))
        x = plant.initial_state()
        for k in range(steps):
            x = plant.step(x, _input_sequence(k * 1e-3), np.zeros(4))
        return x

    alone = {p: run(p) for p in (0.0, 2.0)}
    light, heavy = ArmPlant(ArmParameters()), ArmPlant(ArmParameters(payload=2.0))
    x_l, x_h = light.initial_state(), heavy.initial_state()
    for k in range(300):  # interleaved: each step of one plant between two of the other
        x_l = light.step(x_l, _input_sequence(k * 1e-3), np.zeros(4))
        x_h = heavy.step(x_h, _input_sequence(k * 1e-3), np.zeros(4))
    assert np.array_equal(x_l, alone[0.0]) and np.array_equal(x_h, alone[2.0])
    results = {}
    threads = [
        threading.Thread(target=lambda p=p, i=i: results.__setitem__(i, run(p)))
        for i, p in enumerate((0.0, 2.0, 0.0, 2.0))
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert np.array_equal(results[0], alone[0.0]) and np.array_equal(results[2], alone[0.0])
    assert np.array_equal(results[1], alone[2.0]) and np.array_equal(results[3], alone[2.0])
