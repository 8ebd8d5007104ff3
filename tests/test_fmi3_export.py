"""RobotArm4.fmu as FMI 3.0: the same table and the same generated C as FMI 2.0, arrays of 4.

The FMI 3.0 FMU is built once per session (``robot_arm_fmu3`` in conftest.py). Its
expectations come from the variable table (:func:`nnpid_cosim.fmus.variables.table`); the
reference for the numbers is the FMI 2.0 FMU built from the same sources, and ArmPlant.
"""

from __future__ import annotations

import ctypes
import re
import subprocess
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Model, FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_helpers import compile_c_host  # noqa: E402

from nnpid_cosim.constants import STEP  # noqa: E402
from nnpid_cosim.fmus import variables as V  # noqa: E402
from nnpid_cosim.plants import Q0_HANGING, ArmParameters, ArmPlant  # noqa: E402

TABLE = V.table()
N = 1000  # 1 s
PAYLOAD = 2.0
ARRAYS = ("q", "qd", "i")


def inputs(k: int) -> tuple[np.ndarray, np.ndarray]:
    """u (V) and tau_d (N m) held over step k: a reversal at 0.4 s, a torque pulse."""
    u = np.array([2.0, 4.0, -3.0, 1.5]) * (1.0 if k < 400 else -1.0)
    tau = np.array([0.5, -3.0, 2.0, 0.4]) if 600 <= k < 700 else np.zeros(4)
    return u, tau


def run_slave(fmu, vr: dict[str, int], version: int, n: int = N, **ints: int) -> np.ndarray:
    """A plain CS loop; returns (n + 1, 12) outputs q, qd, i."""
    fmu.instantiate()
    if version == 2:
        fmu.setReal([vr["payload"]], [PAYLOAD])
        if ints:
            fmu.setInteger([vr[k] for k in ints], list(ints.values()))
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.setFloat64([vr["payload"]], [PAYLOAD])
        if ints:
            fmu.setInt64([vr[k] for k in ints], list(ints.values()))
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()

    def outputs() -> np.ndarray:
        if version == 2:
            return np.array(fmu.getReal([vr[name] for name in V.MEASURED_NAMES]))
        return np.array(fmu.getFloat64([vr[a] for a in ARRAYS], nValues=12))

    rows = [outputs()]
    for k in range(n):
        u, tau = inputs(k)
        if version == 2:
            refs = [vr[f"{base}[{j + 1}]"] for base in ("u", "tau_d") for j in range(4)]
            fmu.setReal(refs, [*u, *tau])
            fmu.doStep(k * STEP, STEP)
        else:
            fmu.setFloat64([vr["u"], vr["tau_d"]], [*u, *tau])
            fmu.doStep(k * STEP, STEP)
        rows.append(outputs())
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows)


def open_fmu(path: Path, tmp: Path, cls):
    unzipped = fmpy.extract(str(path), str(tmp))
    md = fmpy.read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="RobotArm4", instanceName="t")
    return fmu, vr, Path(unzipped)


# ---------------------------------------------------------------------- the file itself


def test_fmpy_validate_reports_no_problems(robot_arm_fmu3: Path):
    assert validate_fmu(str(robot_arm_fmu3)) == []


def test_archive_and_model_description_come_from_the_table(robot_arm_fmu3: Path):
    with zipfile.ZipFile(robot_arm_fmu3) as z:
        names = set(z.namelist())
        build = z.read("sources/buildDescription.xml").decode()
        header = z.read("sources/model_variables.h").decode()
    assert {"binaries/x86_64-linux/RobotArm4.so", "sources/fmi3_glue.c",
            "sources/robotarm4_model.c", "sources/arm_casadi.c"} <= names  # fmt: skip
    assert not any(n.startswith("binaries/linux64") for n in names)
    for unit in (
        "fmi3_glue.c",
        "fmi3_stubs.c",
        "glue_core.c",
        "robotarm4_model.c",
        "casadi_unit.c",
    ):
        assert f'<SourceFile name="{unit}"/>' in build
    md = fmpy.read_model_description(str(robot_arm_fmu3))
    assert md.fmiVersion == "3.0" and f'#define M_GUID "{md.guid}"' in header
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == "RobotArm4"
    assert md.numberOfContinuousStates == 12
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].valueReference == 0 and by_name["time"].causality == "independent"
    for name in ("q", "qd", "i", "u", "tau_d", "q0", "i_state"):
        assert by_name[name].shape == (4,), name  # arrays of dimension 4
    for var in TABLE.fmi3_variables():
        v = by_name[var.name]
        assert v.valueReference == var.value_reference
        assert v.causality == var.first.causality
    assert [float(x) for x in by_name["q0"].start.split()] == list(Q0_HANGING)
    # model: a fixed Int64 parameter (1 = full, 2 = quasi-static), settable in every tool
    assert (by_name["model"].type, by_name["model"].causality) == ("Int64", "parameter")
    assert by_name["model"].variability == "fixed" and by_name["model"].start == "1"
    assert [d.variable.name for d in md.derivatives] == ["der(q)", "der(qd)", "der(i_state)"]
    assert [d.variable.derivative.name for d in md.derivatives] == ["q", "qd", "i_state"]


# ---------------------------------------------------------------------- Co-Simulation


def test_cosimulation_fmi3_equals_fmi2(robot_arm_fmu: Path, robot_arm_fmu3: Path, tmp_path: Path):
    fmu2, vr2, _ = open_fmu(robot_arm_fmu, tmp_path / "2", fmpy.fmi2.FMU2Slave)
    fmu3, vr3, _ = open_fmu(robot_arm_fmu3, tmp_path / "3", FMU3Slave)
    two = run_slave(fmu2, vr2, 2)
    three = run_slave(fmu3, vr3, 3)
    assert np.ptp(two[:, :4], axis=0).min() > 0.01  # the arm moves
    np.testing.assert_allclose(three, two, rtol=0, atol=1e-12)
    # and both are the analytical plant
    plant = ArmPlant(ArmParameters(payload=PAYLOAD), backend="casadi")
    x = plant.initial_state(Q0_HANGING)
    for k in range(N):
        x = plant.step(x, *inputs(k))
    np.testing.assert_allclose(three[-1], x, rtol=0, atol=1e-9)


def test_c_host_runs_the_fmi3_binary(robot_arm_fmu: Path, robot_arm_fmu3: Path, tmp_path: Path):
    host = compile_c_host(tmp_path)
    stdin = "\n".join(" ".join(repr(float(v)) for v in np.r_[inputs(k)]) for k in range(N))
    results = {}
    for version, path in ((2, robot_arm_fmu), (3, robot_arm_fmu3)):
        folder = Path(fmpy.extract(str(path), str(tmp_path / f"fmi{version}")))
        run = subprocess.run(
            [str(host), "plant", str(folder), str(PAYLOAD), repr(STEP)],
            input=stdin, capture_output=True, text=True, check=False,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr
        lines = dict(line.split(" ", 1) for line in run.stdout.strip().splitlines())
        assert int(lines["steps"]) == N and float(lines["t"]) == pytest.approx(N * STEP, abs=0)
        results[version] = np.array([float(v) for v in lines["x"].split()])
    np.testing.assert_array_equal(results[3], results[2])  # same C, same numbers


def test_fmi3_errors_name_what_was_wrong(robot_arm_fmu3: Path, tmp_path: Path):
    fmu, vr, _ = open_fmu(robot_arm_fmu3, tmp_path, FMU3Slave)
    messages: list[str] = []

    def logger(env, status, category, message):  # noqa: ANN001 - ctypes callback
        messages.append(message.decode())

    fmu.instantiate(logMessage=logger)
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["payload"]], [-1.0])
    assert "payload" in messages[-1] and "[0, 50]" in messages[-1]
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["u"]], [1.0, 2.0])  # an array of 4 given 2 values
    assert "hold 4 values" in messages[-1]
    with pytest.raises(FMICallException):
        fmu.setInt32([vr["model"]], [2])  # an Int64: the Int64 functions
    assert "has no variables of this type" in messages[-1]
    with pytest.raises(FMICallException):
        fmu.setInt64([vr["model"]], [3])
    assert messages[-1] == (
        "fmi3SetInt64: parameter model = 3 is out of range; accepted: 1..2 "
        "(1 = full, 2 = quasi-static)"
    )
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setInt64([vr["model"]], [2])  # a fixed parameter: settable until initialized
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.setInt64([vr["model"]], [1])
    assert "model is a fixed parameter" in messages[-1]
    fmu.setFloat64([vr["u"]], [5.0, 5.0, -5.0, 5.0])
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.02)  # 20 ms from rest at full voltage in one Radau substep
    assert "did not converge" in messages[-1]
    assert fmu.getFloat64([vr["q"]], nValues=4) == pytest.approx(list(Q0_HANGING), abs=0)
    fmu.freeInstance()


# ---------------------------------------------------------------------- Model Exchange


def test_model_exchange_fmi3_runs_in_fmpy_cvode(robot_arm_fmu3: Path):
    n = 500
    rows = []
    for k in (0, 400):
        u, tau = inputs(k)
        rows += [(k * STEP, u, tau)]
    rows.append((n * STEP, inputs(400)[0], np.zeros(4)))
    signal = np.array(
        [(0.0, *rows[0][1:]), (0.4, *rows[0][1:]), (0.4, *rows[1][1:]), (n * STEP, *rows[1][1:])],
        dtype=[("time", float), ("u", float, (4,)), ("tau_d", float, (4,))],
    )
    result = fmpy.simulate_fmu(
        str(robot_arm_fmu3), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
        stop_time=n * STEP, output_interval=STEP, start_values={"payload": PAYLOAD},
        input=signal, output=["q", "qd"],
    )  # fmt: skip
    keep = np.r_[True, np.diff(result["time"]) > 0]
    q = np.asarray(result["q"])[keep]
    plant = ArmPlant(ArmParameters(payload=PAYLOAD), backend="casadi", substeps=5)
    x = plant.initial_state(Q0_HANGING)
    for k in range(n):
        x = plant.step(x, *inputs(k))
    np.testing.assert_allclose(q[-1], x[:4], rtol=0, atol=1e-7)


def test_nominals_of_the_states_are_the_table_s(robot_arm_fmu3: Path, tmp_path: Path):
    fmu, vr, _ = open_fmu(robot_arm_fmu3, tmp_path, FMU3Model)
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    nominals = (ctypes.c_double * 12)()
    fmu.getNominalsOfContinuousStates(nominals, 12)
    expected = [TABLE.variable(name).nominal for name in V.STATE_NAMES]
    assert list(nominals) == expected and set(expected) == {1.0, 10.0}
    fmu.terminate()
    fmu.freeInstance()


# ---------------------------------------------------------------------- descriptions


def _fmi3_texts(table) -> list[tuple[str, str]]:
    """(element name, text) of every description in the FMI 3.0 model description."""
    from xml.etree import ElementTree

    from nnpid_cosim.fmus import xml3

    root = ElementTree.fromstring(xml3.model_description_xml(table, "{GUID}", "tool"))
    return [
        (e.get("name", e.tag), e.get("description")) for e in root.iter() if e.get("description")
    ]


@pytest.mark.parametrize("name", ["RobotArm4", "pid", "nnpid-ac", "ckf-nnpid"])
def test_fmi3_descriptions_name_no_fmi2_function_and_no_single_joint_of_an_array(name):
    from nnpid_cosim.fmus.controller import controller_recipe

    table = TABLE if name == "RobotArm4" else controller_recipe(name).table
    texts = _fmi3_texts(table)
    arrays = {v.name for v in table.fmi3_variables() if v.is_array}
    assert len(texts) > 15 and len(arrays) >= 7
    assert [(n, t) for n, t in texts if "fmi2" in t.lower()] == []
    assert [(n, t) for n, t in texts if n in arrays and re.search(r"\bjoint \d", t)] == []
    # the FMI 2.0 scalars keep their joint
    assert TABLE.variable("u[2]").description.startswith("drive command of joint 2")


def test_scalars_fmu_validates_and_has_the_fmi2_names(robot_arm_fmu3_scalars: Path):
    assert validate_fmu(str(robot_arm_fmu3_scalars)) == []
    md = fmpy.read_model_description(str(robot_arm_fmu3_scalars))
    names = [v.name for v in md.modelVariables]
    assert md.fmiVersion == "3.0" and names == ["time", *(v.name for v in TABLE.variables)]
    assert all(v.shape in (None, ()) or not v.dimensions for v in md.modelVariables)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["u[2]"].description == TABLE.variable("u[2]").description
    assert [d.variable.name for d in md.derivatives][:2] == ["der(q[1])", "der(q[2])"]


# ---------------------------------------------------------------------- ModelStructure


def _output_dependencies(md) -> dict[str, set[str]]:
    return {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}


def test_an_array_outputs_dependencies_are_the_union_over_its_members(controller_fmu, tmp_path):
    from nnpid_cosim.controllers import controller_law
    from nnpid_cosim.fmus.controller import controller_table
    from nnpid_cosim.fmus.xml3 import model_description_xml

    # a controller FMU: u (each u[j] on r[j] and y[j]) depends on every element of r and y
    md = fmpy.read_model_description(str(controller_fmu("pid", 3)))
    assert _output_dependencies(md) == {"u": {"r", "y"}, "kp": set(), "ki": set(), "kd": set()}
    # members that depend on different arrays: the array depends on the union of theirs
    table = controller_table(controller_law("pid", seed=100), "PID", 1e6)
    split = {"u[1]": [], "u[2]": ["r[2]"], "u[3]": ["y[3]"], "u[4]": []}
    table = replace(table, output_dependencies={**table.output_dependencies, **split})
    xml = tmp_path / "modelDescription.xml"
    xml.write_text(model_description_xml(table, "{guid}", "test"), encoding="utf-8")
    assert _output_dependencies(fmpy.read_model_description(str(xml)))["u"] == {"r", "y"}


# ---------------------------------------------------------------------- value references


@pytest.mark.parametrize("which", ["plant", "controller"])
def test_a_value_reference_equal_to_the_number_of_variables_is_refused(
    which, robot_arm_fmu3: Path, controller_fmu, tmp_path: Path
):
    path = robot_arm_fmu3 if which == "plant" else controller_fmu("pid", 3)
    unzipped = fmpy.extract(str(path), str(tmp_path))
    md = fmpy.read_model_description(unzipped)
    n = len(md.modelVariables)
    assert sorted(v.valueReference for v in md.modelVariables) == list(range(n))  # 0..n-1
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")  # fmt: skip
    messages: list[str] = []

    def logger(env, status, category, message):  # noqa: ANN001 - ctypes callback
        messages.append(message.decode())

    fmu.instantiate(logMessage=logger)
    with pytest.raises(FMICallException) as info:
        fmu.getFloat64([n], nValues=1)
    assert info.value.status == 3  # fmi3Error
    assert messages[-1] == f"fmi3GetFloat64: value reference {n} is not a Float64 variable"
    with pytest.raises(FMICallException) as info:
        fmu.setFloat64([n], [0.0])
    assert info.value.status == 3
    assert messages[-1] == f"fmi3SetFloat64: unknown value reference {n}"
    fmu.freeInstance()
