"""Controllers: PID equivalence of the untrained actor, the no-load benchmark, determinism,
the block contract, and the python-control bridge against the co-simulation master."""

from __future__ import annotations

import control
import numpy as np
import pytest
from reference import reference_class
from reference.actor import command

from nnpid_cosim.blocks import Constant, LinearPlant
from nnpid_cosim.controllers import (
    CONTROLLERS,
    NNPIDAC,
    PAPER_LITERAL,
    PID,
    GradientNNPID,
    HybridCKFNNPID,
    PIDActor,
    controller_settings,
    has_control_law,
    make_controller,
    simc_pid_gains,
)
from nnpid_cosim.controllers.settings import PID_TUNED_GAINS, PID_TUNED_TAU_C
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.experiments.scenarios import run_scenario
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters, ArmPlant
from nnpid_cosim.plants.linear import joint_state_space, joint_transfer_function

TS = 1e-3
NAMES = list(CONTROLLERS)
LAW_NAMES = [n for n in NAMES if has_control_law(n)]  # every registered one
RANDOM_INIT = ("ckf-nnpid", "nnpid-ac", "nnpid-ac-stroud")


@pytest.fixture(scope="module")
def plant():
    return ArmPlant(ArmParameters(payload=0.0), scheme="radau5", h=TS)


def closed_loop(controller, plant, steps):
    """Controller against the nonlinear arm (y = q); returns q (steps+1, 4), u (steps, 4)."""
    x = plant.initial_state(Q0_HANGING)
    q, u = [x[:4]], []
    for _ in range(steps):
        u.append(controller.step_control(Q_REF, x[:4]))
        x = plant.step(x, u[-1], np.zeros(4))
        q.append(x[:4])
    return np.array(q), np.array(u)


# ---------------------------------------------------------------------------------------
# the benchmark
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def no_load_runs():
    return {}


@pytest.mark.parametrize("name", NAMES)
def test_no_load_benchmark_within_one_degree_at_5s(name, no_load_runs):
    """Every joint within 1 deg of the target at t = 5 s, seed 100, stored settings.

    Figures seen (max over joints of |e(5 s)|, deg, with the settings stored on
    2026-12-14): pid 0.392 (joint 2), pid-tuned < 1e-4, nnpid 0.070 (joint 3), ckf-nnpid
    0.094 (joint 2), nnpid-ac 0.0011 (joint 2), nnpid-ac-stroud 0.0009 (joint 2).
    """
    run = run_scenario("no-load", name, seed=100)
    assert not run.diverged, run.error
    err = np.degrees(np.abs(run.q[-1] - Q_REF))
    print(f"{name}: |e(5 s)| = {np.round(err, 4)} deg")
    assert run.time[-1] == pytest.approx(5.0)
    assert np.all(err < 1.0), f"{name}: final errors {err} deg"
    assert np.all(np.abs(run.u) <= 5.0)
    no_load_runs[name] = run


def test_untrained_actor_equals_the_discrete_pid_sample_by_sample(plant):
    """The satlin actor with PID-derived weights and no learning replays the PID exactly."""
    pid = PID()
    q, u_pid = closed_loop(pid, plant, 5000)
    actor = GradientNNPID(eta_out=0.0, eta_hidden=0.0, init="pid")
    u_act = np.array([actor.step_control(Q_REF, qk) for qk in q[:-1]])
    assert np.abs(u_act - u_pid).max() < 1e-12
    assert np.array_equal(actor.effective_gains, pid.effective_gains)
    # and on random signals inside the neurons' linear range (|e| < c_P = 1 rad,
    # |de/dt| < c_D = 5 rad/s), saturating the command now and then
    rng = np.random.default_rng(0)
    pid, actor = PID(), GradientNNPID(eta_out=0.0, eta_hidden=0.0, init="pid")
    steps = 3000
    e = np.clip(np.cumsum(rng.uniform(-4e-3, 4e-3, (steps, 4)), axis=0), -0.9, 0.9)
    r = 0.3 * np.sin(np.linspace(0, 3, steps))[:, None] + np.zeros(4)
    y = r - e
    ups = np.array([pid.step_control(rk, yk) for rk, yk in zip(r, y, strict=True)])
    uas = np.array([actor.step_control(rk, yk) for rk, yk in zip(r, y, strict=True)])
    assert np.abs(ups - uas).max() < 1e-12
    assert np.ptp(ups) > 1.0  # the signals exercised the controller


@pytest.mark.parametrize("activation", ["satlin", "bipolar", "logistic"])
def test_pid_weights_realise_the_gains(activation):
    actor = PIDActor(activation=activation, scales=(1.0, 2.0, 5.0))
    gains = np.array([[25.0, 1.5, -1.0], [10.0, 0.0, 0.3], [-3.0, 7.0, 2.0], [1.0, 1.0, 1.0]])
    w = actor.pid_weights(gains[:, 0], gains[:, 1], gains[:, 2])
    assert np.allclose(actor.effective_gains(w), gains, rtol=1e-14, atol=1e-14)
    # small-signal check of the effective gains by finite differences of the output
    x0 = np.zeros((4, 3))
    for j, scale in enumerate(actor.scales):
        dx = np.zeros((4, 3))
        dx[:, j] = 1e-6
        du = (command(actor, w, x0 + dx)[1] - command(actor, w, x0 - dx)[1]) / (2e-6 * scale)
        assert np.allclose(du, gains[:, j], rtol=1e-6, atol=1e-9)


def test_pid_tuned_gains_are_simc_on_the_linear_joint_models():
    for j in range(4):
        tf = joint_transfer_function(ArmParameters(), j + 1, include_inductance=False)
        num, den = tf.num[0][0], tf.den[0][0]
        k, tau = num[-1] / den[1], den[0] / den[1]
        kp, ki, kd = simc_pid_gains(k, tau, PID_TUNED_TAU_C)
        assert np.allclose([kp, ki, kd], [PID_TUNED_GAINS[g][j] for g in ("kp", "ki", "kd")])
        # SIMC's design: the loop Kc (1 + 1/(tau_I s))(1 + tau_D s) G cancels the lag, so
        # L(s) = (tau_I s + 1) / ((tau_c + theta) tau_I s^2) with tau_I = 4 (tau_c + theta)
        c = control.tf([kd, kp, ki], [1.0, 0.0])
        loop = c * tf
        tc = PID_TUNED_TAU_C + TS / 2
        wc = 1.0 / tc  # |L(j/tc)| ~ 1 near the crossover of the ideal loop
        assert abs(control.evalfr(loop, 1j * wc)) == pytest.approx(
            abs((4j * tc * wc + 1) / (tc * 4 * tc * (1j * wc) ** 2)), rel=1e-6
        )


# ---------------------------------------------------------------------------------------
# determinism, purity, block contract
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_result_bit_for_bit(name, plant):
    a = closed_loop(make_controller(name, seed=7), plant, 300)
    b = closed_loop(make_controller(name, seed=7), plant, 300)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    ctrl = make_controller(name, seed=7)
    closed_loop(ctrl, plant, 50)
    ctrl.initialize(0.0)  # a reset re-draws the same initial state
    c = closed_loop(ctrl, plant, 300)
    assert np.array_equal(a[1], c[1])
    if name in RANDOM_INIT:
        d = closed_loop(make_controller(name, seed=8), plant, 300)
        assert not np.array_equal(a[1], d[1])


@pytest.mark.parametrize("name", NAMES)
def test_block_contract(name):
    ctrl = make_controller(name, seed=3)
    assert ctrl.direct_feedthrough is True and ctrl.sample_period == TS
    assert set(ctrl.input_ports) == {"r", "y"} and set(ctrl.output_ports) == {"u"}
    assert ctrl.input_ports["r"].unit == "rad" and ctrl.output_ports["u"].unit == "V"
    assert all(p.width == 4 for p in (*ctrl.input_ports.values(), *ctrl.output_ports.values()))
    inputs = {"r": Q_REF, "y": Q0_HANGING}
    before = {k: v.copy() for k, v in ctrl.state.items()}
    u1 = ctrl.outputs(0.0, inputs)["u"]
    u2 = ctrl.outputs(0.0, inputs)["u"]
    assert np.array_equal(u1, u2)
    assert all(np.array_equal(before[k], v) for k, v in ctrl.state.items())  # pure
    ctrl.step(0.0, TS, inputs)
    assert np.abs(u1).max() <= 5.0
    # stepping via the block equals the plain stepper
    other = make_controller(name, seed=3)
    assert np.array_equal(other.step_control(Q_REF, Q0_HANGING), u1)
    assert all(np.array_equal(other.state[k], v) for k, v in ctrl.state.items())


def test_registry_refuses_unknown_names_and_lists_the_accepted():
    with pytest.raises(ValueError, match="accepted: 'pid', 'pid-tuned', 'nnpid'"):
        make_controller("lqr")
    assert controller_settings("nnpid-ac-stroud")["rule"] == "stroud53"
    assert make_controller("nnpid-ac").rule == "jia5"
    assert make_controller("nnpid-ac", kd_projection=True).kd_projection is True


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: NNPIDAC(innovation="cost"), "accepted: 'signed', 'value', 'signed-sqrt'"),
        (lambda: NNPIDAC(integral="sum"), "accepted: 'state', 'recurrence'"),
        (lambda: NNPIDAC(rule="gauss"), "accepted rules"),
        (lambda: NNPIDAC(activation="relu"), "accepted: 'bipolar', 'logistic', 'satlin'"),
        (lambda: NNPIDAC(init="zeros"), "accepted: 'random', 'pid'"),
        (lambda: NNPIDAC(time_update="svd"), "'tria' or 'cholesky'"),
        (lambda: NNPIDAC(r_fading=1.5), "r_fading"),
        (lambda: GradientNNPID(jacobian="learned"), "accepted: 'fixed', 'estimated'"),
        (lambda: HybridCKFNNPID(inner_iterations=0), "inner_iterations"),
        (lambda: PID(kp=[1.0, 2.0]), "kp"),
        (lambda: PID(ts=0.0), "ts must be a positive"),
        (lambda: PID(derivative="output"), "'error' or 'measurement'"),
    ],
)
def test_option_refusals(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_anti_windup_freezes_the_integral_while_saturated():
    held, free = PID(anti_windup=True), PID(anti_windup=False)
    for _ in range(200):
        held.step_control(Q_REF, Q0_HANGING)
        free.step_control(Q_REF, Q0_HANGING)
    e = Q_REF - Q0_HANGING
    assert np.allclose(held.state["z"], TS * e)  # only the first sample integrated
    assert np.allclose(free.state["z"], np.minimum(200 * TS * e, 1.0))


def test_nnpid_ac_state_is_inspectable_and_sane(plant):
    ctrl = make_controller("nnpid-ac", seed=100)
    closed_loop(ctrl, plant, 500)
    p = ctrl.covariance
    s = np.array(ctrl.state["S"])
    assert p.shape == (4, 6, 6) and np.array_equal(s, np.tril(s))  # a lower square root
    assert np.all(np.diagonal(s, axis1=1, axis2=2) > 0)  # so P = S S^T is positive definite
    assert np.all(np.linalg.eigvalsh(p) > 0)
    assert ctrl.weights.shape == (4, 6) and ctrl.effective_gains.shape == (4, 3)
    # the counters count samples of 500: integers in [0, 500], as stored in the state
    for counts, key in ((ctrl.guard_events, "guard_events"),
                        (ctrl.downdate_failures, "downdate_failures")):  # fmt: skip
        assert np.array_equal(counts, ctrl.state[key]) and np.all((counts >= 0) & (counts <= 500))
    assert np.all(ctrl.r_noise >= ctrl.r_min)
    assert np.all(ctrl.sensitivity > 0)  # actuator polarity kept


@pytest.mark.parametrize("rule", ["jia5", "stroud53"])
def test_nnpid_ac_square_root_time_updates_agree(rule, plant):
    # the numpy oracle forms the factor either way; the CasADi law always by Cholesky
    opts = {"rule": rule, "q": 1e-4, "seed": 1}
    oracle = reference_class(NNPIDAC)
    a = closed_loop(oracle(**opts, time_update="tria"), plant, 200)[1]
    b = closed_loop(oracle(**opts, time_update="cholesky"), plant, 200)[1]
    c = closed_loop(NNPIDAC(**opts, time_update="tria"), plant, 200)[1]
    assert np.allclose(a, b, rtol=0, atol=1e-9) and np.allclose(a, c, rtol=0, atol=1e-9)
    assert np.ptp(a) > 1.0  # the commands moved (V)


def test_paper_literal_setting_is_selectable_and_runs(plant):
    ctrl = NNPIDAC(**PAPER_LITERAL, seed=0)
    assert ctrl.actor.activation == "logistic" and ctrl.q == 0.0 and ctrl.r_fading is None
    q, u = closed_loop(ctrl, plant, 500)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(u))
    assert np.all(np.isfinite(ctrl.covariance))


# ---------------------------------------------------------------------------------------
# python-control bridge
# ---------------------------------------------------------------------------------------


def linear_arm() -> control.StateSpace:
    """The four continuous per-joint linear models u (V) -> q (rad), one 8-state system."""
    joints = [
        joint_state_space(ArmParameters(), j, include_inductance=False)[0, 0] for j in range(1, 5)
    ]
    return control.append(*joints)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_as_iosys_in_interconnect_matches_the_block_in_the_master(name):
    steps = 150
    cont = linear_arm()
    x0 = np.zeros(cont.nstates)
    x0[0::2] = Q0_HANGING  # states (q, qd) per joint
    # the block in the co-simulation master, with the exactly discretised plant block
    d = Diagram(step=TS)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", make_controller(name, seed=5))
    d.add("plant", LinearPlant(cont, x0=x0, input_unit="V", output_unit="rad"))
    d.connect("ref.y", "ctl.r")
    d.connect("plant.y", "ctl.y")
    d.connect("ctl.u", "plant.u")
    res = d.run(steps * TS)
    # the same controller as a NonlinearIOSystem with control.c2d(zoh) of the plant
    ctl = make_controller(name, seed=5).as_iosys(name="ctl")
    assert ctl.dt == TS and ctl.ninputs == 8 and ctl.noutputs == 4
    disc = control.c2d(cont, TS, "zoh")
    plant_sys = control.ss(
        disc.A, disc.B, disc.C, disc.D, dt=TS, name="plant",
        inputs=[f"u[{j}]" for j in range(1, 5)], outputs=[f"y[{j}]" for j in range(1, 5)],
    )  # fmt: skip
    loop = control.interconnect(
        [ctl, plant_sys],
        inplist=[f"r[{j}]" for j in range(1, 5)],
        outlist=[f"y[{j}]" for j in range(1, 5)] + [f"u[{j}]" for j in range(1, 5)],
        dt=TS,
    )
    t = np.arange(steps) * TS
    resp = control.input_output_response(
        loop, t, np.tile(Q_REF[:, None], (1, steps)), X0=np.concatenate([ctl.x0, x0])
    )
    y_io, u_io = resp.outputs[:4].T, resp.outputs[4:].T
    assert np.abs(u_io - res["ctl.u"][:steps]).max() < 1e-9
    assert np.abs(y_io - res["plant.y"][:steps]).max() < 1e-12
    assert np.ptp(y_io, axis=0).min() > 0.05  # every joint moved (rad)


@pytest.mark.parametrize("name", ["pid-tuned", "nnpid-ac"])
def test_interconnect_auto_connects_the_linearised_plant_by_name(name):
    """The docs/controllers.md example, as written: 1-based names, c2d with a name."""
    import warnings

    from nnpid_cosim.constants import STEP
    from nnpid_cosim.plants.linear import linearize

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a shifted or unconnected signal only warns
        # deviations from the hanging pose, where the holding command is 0 V
        plant = linearize(ArmParameters(), Q0_HANGING, model="quasi-static")
        arm = control.c2d(plant[:4, :], STEP, "zoh", name="arm",
                          outputs=[f"y[{j}]" for j in range(1, 5)])  # fmt: skip
        ctl = make_controller(name, seed=100).as_iosys(name="ctl")
        loop = control.interconnect(
            [ctl, arm],
            inplist=[f"r[{j}]" for j in range(1, 5)] + [f"tau_d[{j}]" for j in range(1, 5)],
            outlist=[f"y[{j}]" for j in range(1, 5)] + [f"u[{j}]" for j in range(1, 5)],
        )
    assert ctl.input_labels[:4] == ["r[1]", "r[2]", "r[3]", "r[4]"]
    assert ctl.output_labels == ["u[1]", "u[2]", "u[3]", "u[4]"]
    steps = 300
    r_dev = Q_REF - Q0_HANGING  # the controllers see only e = r - y: offsets cancel
    inputs = np.zeros((8, steps))
    inputs[:4] = r_dev[:, None]
    resp = control.input_output_response(
        loop, np.arange(steps) * STEP, inputs, X0=np.concatenate([ctl.x0, np.zeros(arm.nstates)])
    )
    # the same loop by hand: x+ = A x + B u, y = C x (joint j of the plant to joint j)
    block = make_controller(name, seed=100)
    x = np.zeros(arm.nstates)
    y_hand, u_hand = [], []
    for _ in range(steps):
        y = arm.C @ x
        u = block.step_control(r_dev, y)
        y_hand.append(y)
        u_hand.append(u)
        x = arm.A @ x + arm.B[:, :4] @ u
    assert np.abs(resp.outputs[:4].T - np.array(y_hand)).max() < 1e-12
    assert np.abs(resp.outputs[4:].T - np.array(u_hand)).max() < 1e-9
    assert np.ptp(np.array(y_hand), axis=0).min() > 0.05  # every joint moved (rad)
