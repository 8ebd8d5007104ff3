"""RobotArm4.fmu against the analytical plant, through three importers and a C host.

The FMU is built once per session (``robot_arm_fmu`` in conftest.py). The reference is
:class:`ArmPlant` evaluated in CasADi's virtual machine (``backend="casadi"``): the same
CasADi functions, evaluated without the generated C, so agreement checks the code
generation, the glue, the variable table and the importers together.

The input sequence (payload 2 kg, h = 1 ms, 2 s): drive commands ``U_A`` for 0-0.5 s,
``-U_A`` for 0.5-1 s, ``U_A`` for 1-1.5 s, ``U_B`` (joint 2 saturated at -5 V) for 1.5-2 s;
a torque pulse ``TAU_PULSE`` for 0.8-0.9 s. Tolerances (measured errors in brackets, on
this machine):

- Co-Simulation (fmpy) vs ArmPlant, same scheme and substeps: 1e-9 rad, 1e-8 rad/s,
  1e-7 A [6e-15 rad, 2e-13 rad/s, 1.4e-12 A];
- Model Exchange (fmpy CVode, rtol 1e-8) vs ArmPlant with 5 Radau substeps (whose own
  error is about 1e-10 rad): 1e-7 rad, 1e-5 rad/s, 1e-4 A [4e-9 rad, 1.5e-7 rad/s, 1e-6 A];
- libcosim vs fmpy (both Co-Simulation): 1e-10 (libcosim's nanosecond clock makes its
  step 1e-3 - 1.1e-16 s);
- the binary rebuilt by ``fmpy compile`` vs the original: bit for bit.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
    fmi2EventInfo,
    fmi2Real,
)
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_helpers import compile_c_host  # noqa: E402

from nnpid_cosim.commands import build_fmu as build_fmu_command  # noqa: E402
from nnpid_cosim.fmus import is_stale  # noqa: E402
from nnpid_cosim.fmus import variables as V  # noqa: E402
from nnpid_cosim.plants import (  # noqa: E402
    PARAMETER_TABLE,
    Q0_HANGING,
    ArmModel,
    ArmParameters,
    ArmPlant,
)

H = 1e-3
N_STEPS = 2000
PAYLOAD = 2.0
U_A = np.array([2.0, 4.0, -3.0, 1.5])
U_B = np.array([-2.0, -7.0, 3.0, -1.5])
TAU_PULSE = np.array([0.5, -3.0, 2.0, 0.4])
#: step indices where an input changes (and the end)
BREAKS = (0, 500, 800, 900, 1000, 1500, 2000)
INPUTS = V.INPUT_NAMES  # u[1..4], tau_d[1..4]
STATES = V.MEASURED_NAMES  # q, qd and the current output i (the state i_state in CS)
TOL_CS = np.repeat([1e-9, 1e-8, 1e-7], 4)  # rad, rad/s, A
TOL_ME = np.repeat([1e-7, 1e-5, 1e-4], 4)


def inputs(k: int) -> np.ndarray:
    """``[u (V), tau_d (N m)]`` held over step k, [k h, (k+1) h)."""
    u = U_A if k < 500 or 1000 <= k < 1500 else (-U_A if k < 1000 else U_B)
    tau = TAU_PULSE if 800 <= k < 900 else np.zeros(4)
    return np.r_[u, tau]


def input_signal() -> np.ndarray:
    """The sequence as fmpy input: two rows at every change (left and right values)."""
    rows = []
    for a, b in zip(BREAKS[:-1], BREAKS[1:], strict=True):
        rows += [(a * H, *inputs(a)), (b * H, *inputs(a))]
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in INPUTS])


def plant_run(n: int = N_STEPS, **kw: object) -> np.ndarray:
    """ArmPlant (CasADi VM) states after 0..n steps of the sequence, shape (n + 1, 12)."""
    plant = ArmPlant(ArmParameters(payload=PAYLOAD), backend="casadi", **kw)
    x = plant.initial_state(Q0_HANGING)
    out = [x]
    for k in range(n):
        x = plant.step(x, inputs(k)[:4], inputs(k)[4:])
        out.append(x)
    return np.array(out)


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    """ArmPlant with the FMU's default scheme (Radau IIA) and substeps."""
    return plant_run(substeps=V.variable("substeps").start)


def as_states(result: np.ndarray) -> np.ndarray:
    """fmpy result -> (rows, 12) states; duplicate rows at events dropped (states are
    continuous there)."""
    keep = np.r_[True, np.diff(result["time"]) > 0]
    result = result[keep]
    np.testing.assert_allclose(result["time"], np.arange(len(result)) * H, atol=1e-12)
    return np.column_stack([result[name] for name in STATES])


def assert_close(actual: np.ndarray, expected: np.ndarray, tol: np.ndarray) -> None:
    err = np.abs(actual - expected).max(axis=0)
    assert actual.shape == expected.shape
    assert np.all(err <= tol), f"max errors per state {err} exceed {tol}"


def simulate_cs(fmu: Path, **start: float) -> np.ndarray:
    result = fmpy.simulate_fmu(
        str(fmu), fmi_type="CoSimulation", stop_time=N_STEPS * H, output_interval=H,
        start_values={"payload": PAYLOAD, **start}, input=input_signal(), output=list(STATES),
    )  # fmt: skip
    return as_states(result)


class Capture:
    """fmpy callbacks whose logger keeps ``(status, category, message)`` tuples."""

    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []

        def log(env, name, status, category, message):  # noqa: ANN001 - ctypes callback
            self.messages.append((status, category.decode(), message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)

    @property
    def last(self) -> str:
        return self.messages[-1][2] if self.messages else ""


@pytest.fixture(scope="module")
def unzipped(robot_arm_fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return Path(fmpy.extract(str(robot_arm_fmu), str(tmp_path_factory.mktemp("unzipped"))))


def slave(unzipped: Path, capture: Capture, guid: str | None = None) -> FMU2Slave:
    md = fmpy.read_model_description(str(unzipped))
    fmu = FMU2Slave(
        guid=md.guid if guid is None else guid, unzipDirectory=str(unzipped),
        modelIdentifier=V.MODEL_IDENTIFIER, instanceName="test",
    )  # fmt: skip
    fmu.instantiate(callbacks=capture.callbacks)
    return fmu


def initialized_slave(unzipped: Path, capture: Capture, payload: float = PAYLOAD) -> FMU2Slave:
    fmu = slave(unzipped, capture)
    fmu.setReal([V.value_reference("payload")], [payload])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu


VR_IN = V.value_references(INPUTS)
VR_X = V.value_references(STATES)


# ---------------------------------------------------------------------- the file itself


def test_fmpy_validate_reports_no_problems(robot_arm_fmu: Path):
    assert validate_fmu(str(robot_arm_fmu)) == []


def test_archive_layout_and_guid(robot_arm_fmu: Path):
    with zipfile.ZipFile(robot_arm_fmu) as z:
        names = set(z.namelist())
        header = z.read("sources/model_variables.h").decode()
        model = z.read("sources/robotarm4_model.c").decode()
    assert {
        "modelDescription.xml",
        "binaries/linux64/RobotArm4.so",
        "sources/fmi2_glue.c",
        "sources/glue_core.c",
        "sources/glue_core.h",
        "sources/robotarm4_model.c",
        "sources/casadi_unit.c",
        "sources/arm_casadi.c",
        "sources/arm_casadi.h",
        "sources/model_variables.h",
    } <= names
    md = fmpy.read_model_description(str(robot_arm_fmu))
    assert f'#define M_GUID "{md.guid}"' in header
    for function in ("arm_radau_substep(", "arm_rhs(", "arm_rhs_quasi_static("):
        assert function in model  # the model file calls the generated maths
    assert md.fmiVersion == "2.0"
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == "RobotArm4"
    assert md.numberOfContinuousStates == 12 and md.numberOfEventIndicators == 0
    src = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert src == ["fmi2_glue.c", "glue_core.c", "robotarm4_model.c", "casadi_unit.c"]


def test_model_description_carries_the_parameter_table(robot_arm_fmu: Path):
    md = fmpy.read_model_description(str(robot_arm_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    defaults = ArmParameters()  # independent of the FMU's table: the dataclass defaults
    for spec in PARAMETER_TABLE:
        v = by_name[spec.name]
        assert (v.causality, v.variability, v.type) == ("parameter", "fixed", "Real")
        assert float(v.start) == getattr(defaults, spec.name)
        assert v.unit == spec.unit and v.unit in units
        assert v.valueReference == V.value_reference(spec.name)
    assert float(by_name["payload"].start) == 0.0 and float(by_name["payload"].max) == 50.0
    for j in range(4):
        assert float(by_name[f"q0[{j + 1}]"].start) == pytest.approx(Q0_HANGING[j], abs=0)
        for name, unit, causality in (
            ("u", "V", "input"),
            ("tau_d", "N.m", "input"),
            ("q", "rad", "output"),
            ("qd", "rad/s", "output"),
            ("i", "A", "output"),
        ):
            v = by_name[f"{name}[{j + 1}]"]
            assert (v.unit, v.causality) == (unit, causality)
    assert {"scheme", "substeps"} <= set(by_name)
    # every variable of the table, with its value reference; states have derivatives
    assert [v.name for v in md.modelVariables] == [v.name for v in V.VARIABLES]
    assert [v.valueReference for v in md.modelVariables] == [v.value_reference for v in V.VARIABLES]
    assert [d.variable.derivative.name for d in md.derivatives] == list(V.STATE_NAMES)
    nominal = {v.name: v.nominal for v in md.modelVariables}
    assert all(nominal[name] is not None and float(nominal[name]) > 0 for name in V.STATE_NAMES)
    assert all(v.unit is None or v.unit in units for v in md.modelVariables)


# ---------------------------------------------------------------------- against the plant


def test_reference_sequence_moves_the_arm(reference: np.ndarray):
    # the comparison below is only as good as the motion: every joint moves, reverses,
    # and the currents reach amperes
    span = reference[:, :4].max(axis=0) - reference[:, :4].min(axis=0)
    assert np.all(span > 0.02)
    assert np.all(reference[:, 4:8].max(axis=0) > 0.1)
    assert np.all(reference[:, 4:8].min(axis=0) < -0.1)
    assert np.abs(reference[:, 8:]).max() > 5.0


def test_cosimulation_matches_the_analytical_plant(robot_arm_fmu: Path, reference: np.ndarray):
    assert_close(simulate_cs(robot_arm_fmu), reference, TOL_CS)


def test_quasi_static_scheme_matches_the_plant(robot_arm_fmu: Path, reference: np.ndarray):
    n = 500  # 0.5 s is enough to tell the schemes apart
    ours = plant_run(n, scheme="quasi-static", substeps=2)
    fmu = simulate_cs(robot_arm_fmu, scheme=2, substeps=2)[: n + 1]
    assert_close(fmu, ours, TOL_CS)
    # and the selector does select: the quasi-static current differs from Radau's
    assert np.abs(fmu[:, 8:] - reference[: n + 1, 8:]).max() > 1e-3


def test_model_exchange_cvode_matches_the_plant(robot_arm_fmu: Path):
    fine = plant_run(substeps=5)  # ArmPlant's own error is ~1e-10 rad with 5 substeps
    result = fmpy.simulate_fmu(
        str(robot_arm_fmu), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
        stop_time=N_STEPS * H, output_interval=H, start_values={"payload": PAYLOAD},
        input=input_signal(), output=list(STATES),
    )  # fmt: skip
    assert_close(as_states(result), fine, TOL_ME)


def test_model_exchange_derivatives_are_the_casadi_rhs(unzipped: Path):
    rng = np.random.default_rng(7)
    capture = Capture()
    md = fmpy.read_model_description(str(unzipped))
    fmu = FMU2Model(
        guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier="RobotArm4",
        instanceName="me",
    )  # fmt: skip
    fmu.instantiate(callbacks=capture.callbacks)
    params = ArmParameters(payload=1.3)
    fmu.setReal([V.value_reference("payload")], [params.payload])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    rhs = ArmModel().rhs
    for _ in range(5):
        x = np.r_[rng.uniform(-2, 2, 4), rng.uniform(-3, 3, 4), rng.uniform(-20, 20, 4)]
        w = np.r_[rng.uniform(-6, 6, 4), rng.uniform(-2, 2, 4)]  # includes saturated u
        fmu.setContinuousStates((fmi2Real * 12)(*x), 12)
        fmu.setReal(VR_IN, list(w))
        dx = (fmi2Real * 12)()
        fmu.getDerivatives(dx, 12)
        expected = np.asarray(rhs(x, w[:4], w[4:], params.to_vector())).ravel()
        np.testing.assert_allclose(np.array(dx), expected, rtol=1e-12, atol=1e-9)
        by_vr = fmu.getReal(V.value_references(V.DERIVATIVE_NAMES))
        np.testing.assert_array_equal(by_vr, np.array(dx))
    fmu.terminate()
    fmu.freeInstance()
    assert capture.messages == []


def test_libcosim_agrees_with_fmpy(robot_arm_fmu: Path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    # libcosim returns NULL silently on a failed load: check the FMU first
    assert validate_fmu(str(robot_arm_fmu)) == []
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))  # ns
    local = CosimLocalSlave(fmu_path=str(robot_arm_fmu), instance_name="arm")
    assert local.ptr(), "libcosim could not load RobotArm4.fmu"
    index = execution.add_local_slave(local)
    assert index >= 0
    names = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    assert all(names[n] == V.value_reference(n) for n in (*INPUTS, *STATES, "payload"))
    override = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    assert execution.add_manipulator(override) and execution.add_observer(observer)
    assert execution.real_initial_value(index, V.value_reference("payload"), PAYLOAD)
    states = [np.zeros(12)]
    for k in range(N_STEPS):
        assert override.slave_real_values(index, VR_IN, list(inputs(k)))
        assert execution.step()
        states.append(np.array(observer.last_real_values(index, VR_X)))
    states[0] = Q0_HANGING.tolist() + [0.0] * 8
    assert execution.status().current_time == N_STEPS * int(round(H * 1e9))
    assert_close(np.array(states), simulate_cs(robot_arm_fmu), np.full(12, 1e-10))


# ---------------------------------------------------------------------- without Python


def test_c_host_runs_1000_steps_without_python(
    robot_arm_fmu: Path, unzipped: Path, reference: np.ndarray, tmp_path: Path
):
    host = compile_c_host(tmp_path)
    n = 1000
    stdin = "\n".join(" ".join(repr(float(v)) for v in inputs(k)) for k in range(n))
    run = subprocess.run(
        [str(host), "plant", str(unzipped), "2.0", "0.001"],
        input=stdin, capture_output=True, text=True, env={"PATH": os.environ.get("PATH", "")},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    lines = dict(line.split(" ", 1) for line in run.stdout.strip().splitlines())
    assert int(lines["steps"]) == n and float(lines["t"]) == 1.0
    x = np.array([float(v) for v in lines["x"].split()])
    assert_close(x[None, :], reference[n][None, :], TOL_CS)


def test_fmpy_compile_rebuilds_an_identical_binary(robot_arm_fmu: Path, tmp_path: Path):
    if shutil.which("cmake") is None:
        pytest.skip("fmpy compile needs cmake")
    rebuilt = tmp_path / "RobotArm4.fmu"
    shutil.copy(robot_arm_fmu, rebuilt)
    run = subprocess.run(
        [sys.executable, "-m", "fmpy", "compile", str(rebuilt)], capture_output=True, text=True
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    with zipfile.ZipFile(robot_arm_fmu) as a, zipfile.ZipFile(rebuilt) as b:
        so = "binaries/linux64/RobotArm4.so"
        assert a.read(so) != b.read(so)  # really rebuilt (by CMake, other flags)
    np.testing.assert_array_equal(simulate_cs(rebuilt), simulate_cs(robot_arm_fmu))


# ---------------------------------------------------------------------- errors


def test_out_of_range_parameters_are_refused_with_a_message(unzipped: Path):
    capture = Capture()
    fmu = slave(unzipped, capture)
    vr = V.value_reference("payload")
    with pytest.raises(FMICallException) as info:
        fmu.setReal([vr], [-1.0])
    assert info.value.status == fmi2Error
    status, category, message = capture.messages[-1]
    assert status == fmi2Error and category == "logStatusError"
    assert "payload" in message and "[0, 50]" in message
    assert fmu.getReal([vr]) == [0.0]  # not stored
    for spec in PARAMETER_TABLE:  # every range of the table is enforced
        bad = spec.lower if spec.lower_open else spec.lower - 1.0
        for value in (bad, math.nan, spec.upper + 1.0 if math.isfinite(spec.upper) else None):
            if value is None:
                continue
            with pytest.raises(FMICallException):
                fmu.setReal([V.value_reference(spec.name)], [value])
            assert spec.name in capture.last
            assert not spec.accepts(value) and not V.variable(spec.name).accepts(value)
        fmu.setReal([V.value_reference(spec.name)], [spec.default])  # the default is accepted
    for name, value in (("scheme", 3), ("substeps", 0)):
        with pytest.raises(FMICallException):
            fmu.setInteger([V.value_reference(name)], [value])
        assert name in capture.last and "out of range" in capture.last
    with pytest.raises(FMICallException):
        fmu.setReal([V.value_reference("q[1]")], [1.0])
    assert "cannot be set" in capture.last
    fmu.freeInstance()


def test_inconsistent_motor_figures_fail_initialization(unzipped: Path):
    capture = Capture()
    fmu = slave(unzipped, capture)
    fmu.setReal([V.value_reference("no_load_current")], [100.0])  # in range, inconsistent
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert "inconsistent motor figures" in capture.last
    fmu.freeInstance()


def test_model_is_a_fixed_integer_checked_when_set_and_at_initialization(unzipped: Path):
    capture = Capture()
    fmu = slave(unzipped, capture)
    vr = V.value_reference("model")
    assert V.variable("model").type == "Integer" and V.variable("model").causality == "parameter"
    with pytest.raises(FMICallException):
        fmu.setInteger([vr], [3])
    assert capture.last == (
        "fmi2SetInteger: parameter model = 3 is out of range; accepted: 1..2 "
        "(1 = full, 2 = quasi-static)"
    )
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([vr], [2])  # a fixed parameter: settable until the end of initialization
    assert fmu.getInteger([vr]) == [2]
    # a state whose model is 3, edited into the serialized bytes, is refused at initialization
    state = fmu.getFMUstate()
    blob = bytearray(fmu.serializeFMUstate(state))
    n_real = sum(v.storage == "Real" for v in V.VARIABLES)
    offset = 80 + 8 * n_real + 4 * V.variable("model").slot
    assert blob[offset : offset + 4] == (2).to_bytes(4, "little")  # the layout of glue_core.h
    blob[offset : offset + 4] = (3).to_bytes(4, "little")
    fmu.setFMUstate(fmu.deSerializeFMUstate(bytes(blob)))
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert capture.last == (
        "fmi2ExitInitializationMode: parameter model = 3 is out of range; accepted: 1..2 "
        "(1 = full, 2 = quasi-static)"
    )
    fmu.freeInstance()


def test_wrong_guid_is_refused(unzipped: Path):
    capture = Capture()
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave(unzipped, capture, guid="{00000000-0000-0000-0000-000000000000}")
    assert "wrong GUID" in capture.last


def test_nan_input_is_refused_and_not_propagated(unzipped: Path):
    capture = Capture()
    fmu = initialized_slave(unzipped, capture)
    twin = initialized_slave(unzipped, Capture())
    w = inputs(0)
    fmu.setReal(VR_IN, list(w))
    twin.setReal(VR_IN, list(w))
    bad = list(w)
    bad[1] = math.nan
    for value in (math.nan, math.inf):
        bad[5] = value
        with pytest.raises(FMICallException):
            fmu.setReal(VR_IN, bad)
        assert "u[2]" in capture.last and "refused" in capture.last
    fmu.doStep(0.0, H)
    twin.doStep(0.0, H)
    x = fmu.getReal(VR_X)
    assert np.all(np.isfinite(x)) and x == twin.getReal(VR_X)  # the old inputs were kept
    fmu.freeInstance()
    twin.freeInstance()


def test_newton_failure_and_misuse_fail_without_changing_the_state(unzipped: Path):
    capture = Capture()
    fmu = initialized_slave(unzipped, capture)
    fmu.setReal(VR_IN, [5.0, 5.0, -5.0, 5.0, 0, 0, 0, 0])
    before = fmu.getReal(VR_X)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.02)  # 20 ms from rest at full voltage in one Radau substep
    assert "did not converge" in capture.last and "newton_tolerance" in capture.last
    assert fmu.getReal(VR_X) == before
    with pytest.raises(FMICallException):
        fmu.doStep(0.5, H)  # the FMU is at t = 0
    assert "currentCommunicationPoint" in capture.last
    with pytest.raises(FMICallException):
        fmu.setReal([V.value_reference("payload")], [1.0])  # fixed after initialization
    assert "fixed parameter" in capture.last
    fmu.doStep(0.0, H)  # still usable
    assert fmu.getReal([V.value_reference("newton_residual")])[0] < 1e-9
    fmu.freeInstance()


def test_fmu_state_get_set_and_serialize(unzipped: Path):
    capture = Capture()
    fmu = initialized_slave(unzipped, capture)
    t = 0.0
    for k in range(50):
        fmu.setReal(VR_IN, list(inputs(k)))
        fmu.doStep(t, H)
        t = (k + 1) * H
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)

    def advance() -> list[float]:
        for k in range(50, 60):
            fmu.setReal(VR_IN, list(inputs(k)))
            fmu.doStep(k * H, H)
        return fmu.getReal(VR_X)

    first = advance()
    fmu.setFMUstate(state)
    assert advance() == first
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    assert advance() == first
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    fmu.freeInstance()
    assert capture.messages == []


def test_event_info_of_model_exchange(unzipped: Path):
    md = fmpy.read_model_description(str(unzipped))
    fmu = FMU2Model(
        guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier="RobotArm4",
        instanceName="me",
    )  # fmt: skip
    capture = Capture()
    fmu.instantiate(callbacks=capture.callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    assert fmu.getReal(VR_X[:4]) == pytest.approx(list(Q0_HANGING), abs=0)
    fmu.exitInitializationMode()
    info = fmi2EventInfo()
    assert fmu.fmi2NewDiscreteStates(fmu.component, ctypes.byref(info)) == 0
    assert not info.newDiscreteStatesNeeded and not info.nextEventTimeDefined
    assert not info.terminateSimulation and not info.valuesOfContinuousStatesChanged
    do_step = fmu.dll.fmi2DoStep  # a Co-Simulation function on a Model Exchange instance
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert do_step(fmu.component, 0.0, H, 1) == fmi2Error
    assert "Co-Simulation function" in capture.last
    fmu.freeInstance()


# ---------------------------------------------------------------------- build and CLI


def test_staleness_and_cli_if_stale(robot_arm_fmu: Path, tmp_path: Path, capsys):
    assert not is_stale(robot_arm_fmu)
    old = tmp_path / "old.fmu"
    shutil.copy(robot_arm_fmu, old)
    os.utime(old, (0, 0))  # older than every source
    assert is_stale(old) and is_stale(tmp_path / "missing.fmu")
    mtime = robot_arm_fmu.stat().st_mtime_ns
    parser = argparse.ArgumentParser()
    build_fmu_command.add_arguments(parser)
    args = parser.parse_args(["--out", str(robot_arm_fmu), "--if-stale"])
    assert build_fmu_command.run(args) == 0
    assert capsys.readouterr().out.strip() == str(robot_arm_fmu.resolve())
    assert robot_arm_fmu.stat().st_mtime_ns == mtime  # up to date: not rebuilt


def test_default_location_is_the_checkout_or_the_user_cache(tmp_path: Path, monkeypatch):
    import nnpid_cosim.fmus.build as build

    checkout = Path(build.__file__).resolve().parent
    if (checkout.parent / "pyproject.toml").is_file():  # this test runs from a checkout
        assert build.default_fmu_dir() == checkout / "build"
    # a non-editable install: the package inside site-packages, no pyproject.toml beside it
    installed = tmp_path / "lib" / "site-packages" / "nnpid_cosim" / "fmus" / "build.py"
    monkeypatch.setattr(build, "__file__", str(installed))
    monkeypatch.setenv("NNPID_COSIM_CACHE", str(tmp_path / "cache"))
    assert build.default_fmu_dir() == tmp_path / "cache" / "fmus"
    assert build.default_fmu_path() == tmp_path / "cache" / "fmus" / "RobotArm4.fmu"
    assert (
        build.default_fmu_path("NNPIDAC", 3) == tmp_path / "cache" / "fmus" / "fmi3" / "NNPIDAC.fmu"
    )
    assert "site-packages" not in str(build.default_fmu_path())
    monkeypatch.delenv("NNPID_COSIM_CACHE")
    assert build.default_fmu_dir() == Path.home() / ".cache" / "nnpid-cosim" / "fmus"


def test_build_fmu_reports_progress(tmp_path: Path, capsys, monkeypatch):
    import nnpid_cosim.fmus.build as build

    stages: list[str] = []
    monkeypatch.setattr(build.shutil, "which", lambda *a, **k: None)  # fails at compiling
    with pytest.raises(build.BuildError):
        build.build_fmu(tmp_path / "A.fmu", progress=stages.append)
    assert stages[0].startswith("generating C") and "writing the sources" in stages[1]
    assert not (tmp_path / "A.fmu").exists()


def test_scalars_needs_fmi_version_3(tmp_path: Path, capsys):
    from nnpid_cosim import cli
    from nnpid_cosim.fmus import build_fmu

    assert cli.main(["build-fmu", "--scalars", "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err
    assert "--scalars applies to --fmi-version 3 (FMI 2 variables are always scalars)" in err
    with pytest.raises(ValueError, match="scalars=True applies to FMI 3.0"):
        build_fmu(tmp_path / "x.fmu", scalars=True)
    assert not (tmp_path / "x.fmu").exists()
