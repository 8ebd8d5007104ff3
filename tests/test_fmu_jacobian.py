"""Directional derivatives of the FMUs: CasADi's exact Jacobians against finite differences.

``fmi2GetDirectionalDerivative`` / ``fmi3GetDirectionalDerivative``, called through fmpy,
give J = d unknowns / d knowns column by column (a unit seed per known). The independent
value is the central finite difference of what the FMU computes without them: the state
derivatives and outputs (Model Exchange, ``RobotArm4``, both values of ``model``), the
outputs u and the diagnostics after r, y are set (Co-Simulation, the PID FMU). They agree to
1e-6 relative to each column's size. NNPID-AC's sample is too curved for finite differences
at that accuracy; its FMU's derivatives are compared with its CasADi Jacobian.
``<ModelStructure>`` declares the Jacobian's structural sparsity: no entry outside it is
nonzero.
"""

from __future__ import annotations

import ctypes
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model, FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Model, FMU3Slave  # noqa: E402

from nnpid_cosim.fmus import variables as V  # noqa: E402
from nnpid_cosim.plants import Q0_HANGING  # noqa: E402

X = np.r_[
    np.asarray(Q0_HANGING) + [0.1, 0.2, -0.3, 0.4], 0.5, -0.4, 0.3, -0.2, 1.0, -2.0, 3.0, -1.0
]
U = np.array([2.0, 4.0, -3.0, 1.5])
TAU = np.array([0.5, -1.0, 0.3, 0.2])
RTOL = 1e-6
ARRAYS_OUT = ("der(q)", "der(qd)", "der(i_state)", "q", "qd", "i")
ARRAYS_IN = ("q", "qd", "i_state", "u", "tau_d")


def open_fmu(path: Path, tmp: Path, cls, name: str):
    unzipped = fmpy.extract(str(path), str(tmp))
    md = fmpy.read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=name, instanceName="j")
    return fmu, vr, md


def assert_columns_close(exact: np.ndarray, fd: np.ndarray) -> None:
    """Each column equal to RTOL relative to its largest entry."""
    scale = np.maximum(np.abs(fd).max(axis=0), 1e-300)
    assert np.all(np.abs(exact - fd) <= RTOL * scale), np.abs(exact - fd).max(axis=0) / scale


class Plant:
    """The plant's Model Exchange instance seen as F(z) = (der(x), q, qd, i), z = (x, u, tau_d)."""

    def __init__(self, path: Path, tmp: Path, version: int, model: int) -> None:
        cls = FMU2Model if version == 2 else FMU3Model
        self.fmu, self.vr, _ = open_fmu(path, tmp, cls, "RobotArm4")
        self.version = version
        fmu = self.fmu
        fmu.instantiate()
        if version == 2:
            fmu.setupExperiment(startTime=0.0)
            fmu.setInteger([self.vr["model"]], [model])
            fmu.enterInitializationMode()
        else:
            fmu.setInt64([self.vr["model"]], [model])
            fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        if version == 2:
            fmu.newDiscreteStates()
        else:
            fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()

    def refs(self, names) -> list[int]:
        return [self.vr[n] for n in names]

    def evaluate(self, z: np.ndarray) -> np.ndarray:
        fmu = self.fmu
        fmu.setContinuousStates((ctypes.c_double * 12)(*z[:12]), 12)
        dx = (ctypes.c_double * 12)()
        if self.version == 2:
            fmu.setReal(self.refs(V.INPUT_NAMES), list(z[12:]))
            fmu.getDerivatives(dx, 12)
            out = fmu.getReal(self.refs(V.OUTPUT_NAMES))
        else:
            fmu.setFloat64(self.refs(("u", "tau_d")), list(z[12:]))
            fmu.getContinuousStateDerivatives(dx, 12)
            out = fmu.getFloat64(self.refs(("q", "qd", "i")), nValues=12)
        return np.r_[np.array(dx), out]

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """J (24 x 20) from the FMU's directional derivatives at z, one unit seed per known."""
        self.evaluate(z)
        columns = []
        if self.version == 2:
            unknowns = self.refs(V.JACOBIAN_UNKNOWNS)
            for name in V.JACOBIAN_KNOWNS:
                columns.append(self.fmu.getDirectionalDerivative(unknowns, [self.vr[name]], [1.0]))
        else:
            unknowns = self.refs(ARRAYS_OUT)
            for array in ARRAYS_IN:
                for k in range(4):
                    seed = np.eye(4)[k]
                    columns.append(self.fmu.getDirectionalDerivative(
                        unknowns, [self.vr[array]], list(seed), nSensitivity=24
                    ))  # fmt: skip
        return np.array(columns).T


def central_differences(f, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    columns = []
    for k in range(len(z)):
        step = h * max(1.0, abs(z[k]))
        zp, zm = z.copy(), z.copy()
        zp[k] += step
        zm[k] -= step
        columns.append((f(zp) - f(zm)) / (2 * step))
    return np.array(columns).T


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def version_path(request, robot_arm_fmu, robot_arm_fmu3):
    return request.param, robot_arm_fmu if request.param == 2 else robot_arm_fmu3


@pytest.mark.parametrize("model", [1, 2], ids=["full", "quasi-static"])
def test_model_exchange_directional_derivatives_are_the_finite_differences(
    version_path, model, tmp_path
):
    version, path = version_path
    plant = Plant(path, tmp_path, version, model)
    z = np.r_[X, U, TAU]
    exact = plant.jacobian(z)
    fd = central_differences(plant.evaluate, z)
    assert exact.shape == (24, 20)
    stiff = np.abs(exact).max() > 1e5  # the electrical part: d der(i_state) / d i_state = -R/L
    assert stiff == (model == 1)
    assert_columns_close(exact, fd)
    # the declared structure holds every nonzero (the default model's; quasi-static adds i(u))
    table = V.table()
    allowed = np.zeros((24, 20), dtype=bool)
    deps = {**table.derivative_dependencies, **table.output_dependencies}
    for row, name in enumerate(V.JACOBIAN_UNKNOWNS):
        for dep in deps[name]:
            allowed[row, V.JACOBIAN_KNOWNS.index(dep)] = True
    if model == 2:  # i = (V_a - k N qd)/R
        allowed[20:, 4:8] = allowed[20:, 12:16] = True
    assert np.all(exact[~allowed] == 0.0)
    plant.fmu.terminate()
    plant.fmu.freeInstance()


def test_plant_model_description_declares_directional_derivatives(robot_arm_fmu, robot_arm_fmu3):
    for path, attribute in (
        (robot_arm_fmu, "providesDirectionalDerivative"),
        (robot_arm_fmu3, "providesDirectionalDerivatives"),
    ):
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
        for tag in ("ModelExchange", "CoSimulation"):
            assert root.find(tag).get(attribute) == "true", (path, tag)


@pytest.mark.parametrize("name,version", [("pid", 2), ("pid", 3), ("nnpid-ac", 2)])
def test_controller_directional_derivatives_are_the_finite_differences(
    controller_fmu, name, version, tmp_path
):
    from nnpid_cosim.fmus.controller import controller_identifier

    path = controller_fmu(name, version)
    cls = FMU2Slave if version == 2 else FMU3Slave
    fmu, vr, md = open_fmu(path, tmp_path, cls, controller_identifier(name))
    fmu.instantiate()
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    n_out = 4 * len(outputs) if version == 3 else len(outputs)

    def evaluate(z: np.ndarray) -> np.ndarray:
        if version == 2:
            fmu.setReal([vr[f"{b}[{j + 1}]"] for b in "ry" for j in range(4)], list(z))
            return np.array(fmu.getReal([vr[n] for n in outputs]))
        fmu.setFloat64([vr["r"], vr["y"]], list(z))
        return np.array(fmu.getFloat64([vr[n] for n in outputs], nValues=n_out))

    z = np.array([0.7, -0.5, 1.0, 0.5, 0.65, -0.45, 1.02, 0.48])  # r, y (rad): unsaturated
    for k in range(3):  # a few samples in, so the learning law's weights have moved
        evaluate(z + 0.01 * k)
        fmu.doStep(k * 1e-3, 1e-3)
    evaluate(z)
    columns = []
    for k in range(8):
        seed = np.eye(8)[k]
        if version == 2:
            refs = [vr[f"{b}[{j + 1}]"] for b in "ry" for j in range(4)]
            columns.append(fmu.getDirectionalDerivative([vr[n] for n in outputs], refs, list(seed)))
        else:
            columns.append(fmu.getDirectionalDerivative(
                [vr[n] for n in outputs], [vr["r"], vr["y"]], list(seed), nSensitivity=n_out
            ))  # fmt: skip
    exact = np.array(columns).T
    assert np.abs(exact[:4]).max() > 1.0  # u depends on r and y (V/rad)
    if name == "pid":
        assert_columns_close(exact, central_differences(evaluate, z))
    else:
        # NNPID-AC's sample is smooth but so curved here that central differences converge
        # only below h = 1e-8 (11.51 at h = 1e-6, 11.4260 at 1e-8, for 11.4251): compare
        # with its CasADi Jacobian at the same state, which the FMU's C was generated from
        from nnpid_cosim.controllers import controller_law
        from nnpid_cosim.fmus.jacobians import controller_jacobian

        law = controller_law(name, seed=100)
        x = np.asarray(law.initial_state, dtype=float)
        p = np.array([q.value for q in law.parameters], dtype=float)
        for k in range(3):
            x = np.asarray(law.function(x, z[:4] + 0.01 * k, z[4:] + 0.01 * k, p)[0]).ravel()
        expected = np.asarray(controller_jacobian(law).function(x, z[:4], z[4:], p))
        np.testing.assert_allclose(exact, expected, rtol=1e-9, atol=1e-9)
    fmu.terminate()
    fmu.freeInstance()


def test_a_directional_derivative_of_a_parameter_is_refused_with_its_name(robot_arm_fmu3, tmp_path):
    fmu, vr, _ = open_fmu(robot_arm_fmu3, tmp_path, FMU3Slave, "RobotArm4")
    messages: list[str] = []

    def logger(env, status, category, message):  # noqa: ANN001 - ctypes callback
        messages.append(message.decode())

    fmu.instantiate(logMessage=logger)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    # Co-Simulation: the outputs do not depend on the inputs (no direct feedthrough)
    assert (
        fmu.getDirectionalDerivative([vr["q"]], [vr["u"]], [1.0] * 4, nSensitivity=4) == [0.0] * 4
    )
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([vr["q"]], [vr["payload"]], [1.0], nSensitivity=4)
    assert messages[-1] == (
        "fmi3GetDirectionalDerivative: payload is not a known of the Jacobian (an input or a "
        "continuous state)"
    )
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([vr["q"]], [vr["u"]], [1.0], nSensitivity=4)
    assert (
        messages[-1]
        == "fmi3GetDirectionalDerivative: the value references hold 4 values, nValues is 1"
    )
    fmu.terminate()
    fmu.freeInstance()
