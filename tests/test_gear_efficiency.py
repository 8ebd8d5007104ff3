"""The gear efficiency eta: statics, the linear models, the baselines' laws, the FMUs, the
refusals, and that the default (eta = 1) leaves every result the same to the bit.

The plant's torque at the joint is eta N k i and its back-EMF k N qd
(:mod:`nnpid_cosim.plants.arm`). The independent numbers here come from statics by hand: at
rest the motor holds the gravity torque, eta N k i = G(q), so the holding current scales by
1/eta.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.controllers import NMPC, ComputedTorque
from nnpid_cosim.experiments.scenarios import build_diagram, run_scenario
from nnpid_cosim.experiments.tasks import ADAPTATION_TASKS
from nnpid_cosim.plants import PARAMETER_TABLE, Q0_HANGING, Q_REF, ArmParameters, ArmPlant
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.linear import joint_state_space, joint_transfer_function, linearize

ETA = 0.8
PAYLOAD = 2.0
N_STEPS = 500  # 0.5 s of the FMU runs


def _hand_holding_current(q: np.ndarray, payload: float, eta: float) -> np.ndarray:
    """i = G(q) / (eta N k) (A), from statics by hand: G of the rods at mid-length and the
    payload at the tip, k from the paper's five motor figures."""
    g, l2, l3, l4, m2, m3, m4 = 9.81, 0.25, 0.25, 0.10, 0.40, 0.30, 0.10
    c2, c23, c234 = (math.cos(sum(q[1 : j + 1])) for j in (1, 2, 3))
    g4 = g * (m4 / 2 + payload) * l4 * c234
    g3 = g * (m3 * l3 / 2 + (m4 + payload) * l3) * c23 + g4
    g2 = g * (m2 * l2 / 2 + (m3 + m4 + payload) * l2) * c2 + g3
    v, w0, stall, i0 = 6.0, 316.0, 0.402, 0.008
    k = v / (w0 + v * i0 / stall)
    return np.array([0.0, g2, g3, g4]) / (eta * 100.0 * k)


# ----------------------------------------------------------------------------- statics


def test_the_holding_current_scales_by_one_over_the_efficiency():
    """The plant held at q_ref with 2 kg by the command of statics stays at rest, and its
    current is G / (eta N k): 1/0.8 = 1.25 times the ideal gear's."""
    hand = {eta: _hand_holding_current(Q_REF, PAYLOAD, eta) for eta in (1.0, ETA)}
    np.testing.assert_allclose(hand[ETA][1:] / hand[1.0][1:], 1.25, rtol=1e-12)
    for eta in (1.0, ETA):
        params = ArmParameters(payload=PAYLOAD, gear_efficiency=eta)
        k, resistance, _ = (float(v) for v in shared_model().motor_constants(params.to_vector()))
        u = 5.0 / 6.0 * resistance * hand[eta]  # V_a = R i at rest, u = (u_max/V_s) V_a
        np.testing.assert_allclose(shared_model().holding_command(Q_REF, params), u, rtol=1e-12)
        plant = ArmPlant(params, backend="casadi")
        x = np.concatenate([Q_REF, np.zeros(4), hand[eta]])
        for _ in range(200):
            x = plant.step(x, u, np.zeros(4))
        assert np.abs(x[:4] - Q_REF).max() < 1e-9  # at rest: the statics hold
        np.testing.assert_allclose(x[8:], hand[eta], rtol=1e-9, atol=1e-12)
    # the ideal gear's command lets the lossy arm sag
    params = ArmParameters(payload=PAYLOAD, gear_efficiency=ETA)
    plant = ArmPlant(params, backend="casadi")
    x = np.concatenate([Q_REF, np.zeros(4), hand[1.0]])
    u_ideal = 5.0 / 6.0 * float(shared_model().motor_constants(params.to_vector())[1]) * hand[1.0]
    for _ in range(200):
        x = plant.step(x, u_ideal, np.zeros(4))
    assert np.degrees(np.abs(x[1:4] - Q_REF[1:4])).max() > 0.1


def test_the_linear_models_carry_the_efficiency_on_the_torque_only():
    """Linearised at rest at q_ref, d(qdd)/di = eta N k M^-1 and d(di/dt)/dqd = -k N / L: the
    efficiency on the torque, the full back-EMF; the joint model and its transfer function
    agree with the linearised arm."""
    params = ArmParameters(payload=PAYLOAD, gear_efficiency=ETA)
    p = params.to_vector()
    k, _, _ = (float(v) for v in shared_model().motor_constants(p))
    lin = linearize(params, Q_REF)
    mass = np.asarray(shared_model().mass_matrix(Q_REF, p))
    np.testing.assert_allclose(lin.A[4:8, 8:], ETA * 100 * k * np.linalg.inv(mass), rtol=1e-9)
    np.testing.assert_allclose(np.diag(lin.A[8:, 4:8]), -k * 100 / params.armature_inductance,
                               rtol=1e-12)  # fmt: skip
    idx = [0, 4, 8]  # the base joint decouples at rest
    joint = joint_state_space(params, joint=1, q=Q_REF)
    np.testing.assert_allclose(joint.A, lin.A[np.ix_(idx, idx)], rtol=1e-9)
    w = np.logspace(0, 4, 12)
    for inductance in (True, False):
        tf = joint_transfer_function(params, 2, include_inductance=inductance)
        ss = joint_state_space(params, 2, include_inductance=inductance)
        np.testing.assert_allclose(tf(1j * w), ss[0, 0](1j * w), rtol=1e-9)


# ------------------------------------------------------------------ the default, to the bit


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return h.hexdigest()[:20]


#: SHA-256 (first 20 hex digits) of default results, recorded with the code from before the
#: gear efficiency existed (x86-64 Linux, the project's compiler flags: no FMA, no
#: fast-math): eta = 1 must change none of them.
PINNED = {
    "plant/radau5/compiled": "1cbdb756e60b0adb3014",
    "plant/radau5/casadi": "1cbdb756e60b0adb3014",
    "plant/quasi-static/compiled": "e3ee4db7c35b474a463a",
    "plant/quasi-static/casadi": "e3ee4db7c35b474a463a",
    "rhs": "4b09d6bf0641b9015b42",
    "rhs_qs": "312324b89db3d39bfe48",
    "hold": "c040b893258eea7d2d65",
    "lin/full": "680a64dcd82bedd2cdc4",
    "lin/quasi-static": "b9a0eb72309716486cdc",
    "joint_ss": "693c1fe37984a70a58f4",
    "computed-torque": "612f1f361d6594a812f3",
    "tau_m": "dc7929ddd127980d6d0c",
}


@pytest.mark.parametrize("scheme", ["radau5", "quasi-static"])
@pytest.mark.parametrize("backend", ["compiled", "casadi"])
def test_the_default_plant_is_the_same_to_the_bit(scheme, backend):
    plant = ArmPlant(ArmParameters(), scheme=scheme, backend=backend)
    x, rows = plant.initial_state(), []
    for k in range(300):
        u = np.array([5.0, 3.0, -2.0, 1.0]) * np.sin(0.01 * k)
        x = plant.step(x, u, np.array([0.1, -0.2, 0.3, 0.0]))
        rows.append(np.array(x))
    assert _digest(*rows) == PINNED[f"plant/{scheme}/{backend}"]


def test_the_default_models_and_laws_are_the_same_to_the_bit():
    model, params = shared_model(), ArmParameters()
    p, x = params.to_vector(), np.linspace(-1, 1, 12)
    u, tau = [1, 2, -3, 4], [0.1, 0.2, 0.3, 0.4]
    got = {
        "rhs": _digest(model.rhs(x, u, tau, p)),
        "rhs_qs": _digest(model.rhs_quasi_static(x[:8], u, tau, p)),
        "hold": _digest(model.holding_command(Q_REF, params),
                        model.holding_command(Q_REF, params.replace(payload=2.0))),
        "joint_ss": _digest(joint_state_space(params, 2).A, joint_state_space(params, 2).B),
    }  # fmt: skip
    for kind in ("full", "quasi-static"):
        lin = linearize(params, Q_REF, model=kind)
        got[f"lin/{kind}"] = _digest(lin.A, lin.B, lin.C, lin.D)
    # the settings the digest was pinned with (the bandwidth rule; the registered ones are
    # the tuner's since the tuning run, which changes the run, not the model)
    from nnpid_cosim.controllers.settings import BASELINE_RULE_SETTINGS

    run = run_scenario("no-load", "computed-torque", seed=100, t_end=0.3, mode="normal",
                       controller_options=BASELINE_RULE_SETTINGS["computed-torque"])  # fmt: skip
    got["computed-torque"] = _digest(run.q, run.u, run.y)
    logged = build_diagram("no-load", "pid", seed=100).run(0.2, record=["plant.tau_m"],
                                                           mode="normal")  # fmt: skip
    got["tau_m"] = _digest(logged["plant.tau_m"])
    assert got == {k: PINNED[k] for k in got}


# ----------------------------------------------------------------- the mismatch task


def test_the_mismatch_task_has_the_lossy_gear_and_the_baselines_keep_their_nominal_model():
    """On ``parameter-mismatch`` the plant has eta = 0.8 and the baselines assume the nominal
    arm: their first command equals the one on the nominal plant (same r and y), and differs
    from that of a controller told the mismatched plant."""
    task = ADAPTATION_TASKS["parameter-mismatch"]
    assert dict(task.plant_parameters)["gear_efficiency"] == ETA
    mismatched = ArmParameters(**dict(task.plant_parameters))
    for name in ("computed-torque", "lqr-i", "nmpc"):
        d = build_diagram(task, name, seed=100)
        assert d.blocks["plant"].params == mismatched
        assert d.blocks["controller"].model == ArmParameters()
        first = {s: run_scenario(s, name, seed=100, t_end=0.002, mode="normal").u[0]
                 for s in ("no-load", "parameter-mismatch")}  # fmt: skip
        np.testing.assert_array_equal(first["parameter-mismatch"], first["no-load"])
    told = ComputedTorque(model=mismatched)
    told_u = run_scenario(task, told, seed=100, t_end=0.002, mode="normal").u[0]
    nominal_u = run_scenario(task, "computed-torque", seed=100, t_end=0.002, mode="normal").u[0]
    assert np.abs(told_u - nominal_u).max() > 1e-3


def test_the_computed_torque_law_divides_by_its_models_efficiency():
    """The command's torque part R tau / (eta N k) scales by 1/eta; the back-EMF part does not
    (at rest, y = r at a pose with gravity: the command is the holding command)."""
    for eta in (1.0, ETA):
        model = ArmParameters(gear_efficiency=eta)
        ctrl = ComputedTorque(model=model, velocity_filter=0.0, backend="casadi")
        ctrl.state = {"y_prev": Q_REF.copy(), "qd_est": np.zeros(4), "started": np.ones(1)}
        u = ctrl.step_control(Q_REF, Q_REF)
        np.testing.assert_allclose(u, 5 / 6 * 0.28329 * _hand_holding_current(Q_REF, 0.0, eta),
                                   rtol=1e-4)  # fmt: skip
        np.testing.assert_allclose(u, shared_model().holding_command(Q_REF, model), rtol=1e-12)


def test_the_nmpc_model_holds_with_its_models_efficiency():
    """NMPC's holding command is the statics' R G / (eta N k) (V_s/u_max)^-1, and its
    prediction model F keeps the arm at rest under it; the command of the ideal gear lets
    the lossy model's arm sag."""
    from nnpid_cosim.controllers.laws.nmpc_law import _prediction_functions

    x0 = np.concatenate([Q_REF, np.zeros(4)])
    ctrl = NMPC()
    step, hold_fn = _prediction_functions(ctrl.substeps, ctrl.decision_period)
    for eta in (1.0, ETA):
        model = ArmParameters(gear_efficiency=eta)
        pm = NMPC(model=model).law.parameter_values[-len(model.to_vector()) :]
        np.testing.assert_array_equal(pm, model.to_vector())  # the law's model parameters
        hold = np.asarray(hold_fn(Q_REF, pm)).reshape(-1)
        np.testing.assert_allclose(hold, shared_model().holding_command(Q_REF, model), rtol=1e-12)
        np.testing.assert_allclose(hold, 5 / 6 * 0.28329 * _hand_holding_current(Q_REF, 0.0, eta),
                                   rtol=1e-4)  # fmt: skip
        rest = np.asarray(step(x0, hold, pm)[0]).reshape(-1)
        assert np.abs(rest - x0).max() < 1e-12
    ideal = shared_model().holding_command(Q_REF, ArmParameters())
    sag = np.asarray(step(x0, ideal, pm)[0]).reshape(-1)  # the eta = 0.8 model
    assert np.all(sag[5:8] < 0) and sag[5:7].max() < -1e-3  # joints 2-4 start to fall (rad/s)


# ---------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (0.0, r"ArmParameters.gear_efficiency = 0.0 1 is out of range; accepted: \(0, 1\] 1 "
              r"\(gear efficiency eta"),
        (-0.5, r"ArmParameters.gear_efficiency = -0.5 1 is out of range; accepted: \(0, 1\]"),
        (1.2, r"ArmParameters.gear_efficiency = 1.2 1 is out of range; accepted: \(0, 1\]"),
        (math.nan, r"ArmParameters.gear_efficiency = nan 1 is out of range; accepted: \(0, 1\]"),
        ("0.8", r"ArmParameters.gear_efficiency must be a number in \(0, 1\] 1, got '0.8'"),
        (True, r"ArmParameters.gear_efficiency must be a number in \(0, 1\] 1, got True"),
    ],
)  # fmt: skip
def test_a_gear_efficiency_outside_0_1_or_not_a_number_is_refused(value, message):
    with pytest.raises(ValueError, match=message):
        ArmParameters(gear_efficiency=value)
    with pytest.raises(ValueError, match=message):
        ArmPlantBlock(parameters={"gear_efficiency": value})
    spec = next(s for s in PARAMETER_TABLE if s.name == "gear_efficiency")
    assert (spec.default, spec.unit, spec.range_text()) == (1.0, "1", "(0, 1]")
    assert ArmParameters(gear_efficiency=1.0).gear_efficiency == 1.0  # the bound itself


# ------------------------------------------------------------------------------- FMUs


def _inputs(k: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.array([2.0, 4.0, -3.0, 1.5]) * (1.0 if k < 250 else -1.0)
    tau = np.array([0.5, -3.0, 2.0, 0.4]) if 300 <= k < 350 else np.zeros(4)
    return u, tau


def _plant_outputs(eta: float) -> np.ndarray:
    plant = ArmPlant(ArmParameters(payload=PAYLOAD, gear_efficiency=eta), backend="casadi")
    x = plant.initial_state(Q0_HANGING)
    rows = [x]
    for k in range(N_STEPS):
        x = plant.step(x, *_inputs(k))
        rows.append(x)
    return np.array(rows)


def _fmu_outputs(path, version: int, eta: float, tmp) -> np.ndarray:
    """A CS loop of the FMU with gear_efficiency set through fmpy: (N_STEPS + 1, 12)."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    from nnpid_cosim.fmus import variables as V

    unzipped = fmpy.extract(str(path), str(tmp))
    md = fmpy.read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cls = FMU2Slave if version == 2 else FMU3Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="RobotArm4",
              instanceName="gear")  # fmt: skip
    fmu.instantiate()
    start = ([vr["payload"], vr["gear_efficiency"]], [PAYLOAD, eta])
    if version == 2:
        fmu.setReal(*start)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.setFloat64(*start)
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()

    def outputs() -> np.ndarray:
        if version == 2:
            return np.array(fmu.getReal([vr[n] for n in V.MEASURED_NAMES]))
        return np.array(fmu.getFloat64([vr[a] for a in ("q", "qd", "i")], nValues=12))

    rows = [outputs()]
    for k in range(N_STEPS):
        u, tau = _inputs(k)
        if version == 2:
            refs = [vr[f"{b}[{j + 1}]"] for b in ("u", "tau_d") for j in range(4)]
            fmu.setReal(refs, [*u, *tau])
        else:
            fmu.setFloat64([vr["u"], vr["tau_d"]], [*u, *tau])
        fmu.doStep(k * 1e-3, 1e-3)
        rows.append(outputs())
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows)


@pytest.fixture(scope="module")
def plant_outputs() -> dict[float, np.ndarray]:
    return {eta: _plant_outputs(eta) for eta in (1.0, ETA)}


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmus_expose_the_efficiency_and_change_as_the_plant_does(
    version, robot_arm_fmu, robot_arm_fmu3, plant_outputs, tmp_path
):
    """gear_efficiency is a fixed Real parameter of both FMUs with the table's start, unit
    and range; set to 0.8 through fmpy the FMU's outputs (q, qd, i) move as the analytical
    plant's do, within 1e-9."""
    import fmpy

    path = robot_arm_fmu if version == 2 else robot_arm_fmu3
    md = fmpy.read_model_description(str(path))
    var = {v.name: v for v in md.modelVariables}["gear_efficiency"]
    assert (var.causality, var.variability, var.unit) == ("parameter", "fixed", "1")
    assert float(var.start) == 1.0 and float(var.max) == 1.0 and float(var.min) == 0.0
    fmu = {eta: _fmu_outputs(path, version, eta, tmp_path / str(eta)) for eta in (1.0, ETA)}
    change = fmu[ETA] - fmu[1.0]
    expected = plant_outputs[ETA] - plant_outputs[1.0]
    assert np.abs(expected[:, :4]).max() > 1e-2  # the efficiency moves the arm (rad)
    np.testing.assert_allclose(change, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fmu[ETA], plant_outputs[ETA], rtol=0, atol=1e-9)
