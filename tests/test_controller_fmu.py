"""Controller FMUs (``build-fmu --controller NAME``): the file, and the Python block's semantics.

The FMUs are built once per session (``controller_fmu`` in conftest.py, seed 100). The
reference is the controller's numpy oracle (``tests/reference``: the readable numpy
implementation, not the CasADi function the FMU is generated from), stepped sample by
sample with :meth:`step_control`.
"""

from __future__ import annotations

import argparse
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu  # noqa: E402
from reference import make_reference  # noqa: E402

from nnpid_cosim.cli import main  # noqa: E402
from nnpid_cosim.commands import build_fmu as build_fmu_command  # noqa: E402
from nnpid_cosim.constants import STEP, WEIGHT_LIMIT  # noqa: E402
from nnpid_cosim.controllers import controller_law  # noqa: E402
from nnpid_cosim.fmus.controller import controller_table, parameter_name  # noqa: E402

R = np.array([0.3, -1.0, 0.4, 0.2])
Y0 = np.array([0.0, -1.5707963267948966, 0.0, 0.0])
NAMES = ("pid", "nnpid-ac")


class Slave:
    """A controller FMU through fmpy's FMU2Slave, with callbacks of its own whose logger
    prints the FMU's messages (the tests read them with capsys). Not fmpy's default
    callbacks: their native logger proxy forwards to whichever Python logger was given to
    ``fmpy.logging.addLoggerProxy`` last, which may be gone by then."""

    def __init__(self, path: Path, tmp: Path) -> None:
        unzipped = fmpy.extract(str(path), str(tmp))
        self.model_description = fmpy.read_model_description(unzipped)
        self.vr = {v.name: v.valueReference for v in self.model_description.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.model_description.guid, unzipDirectory=unzipped,
            modelIdentifier=self.model_description.coSimulation.modelIdentifier, instanceName="ctl",
        )  # fmt: skip

        def log(env, name, status, category, message):  # noqa: ANN001 - ctypes callback
            print(message.decode())  # the glue passes the formatted text ('%' doubled)

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu.instantiate(callbacks=self.callbacks)

    def start(self, **parameters: float) -> Slave:
        for name, value in parameters.items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def refs(self, base: str) -> list[int]:
        return [self.vr[f"{base}[{j + 1}]"] for j in range(4)]

    def set_inputs(self, r: np.ndarray, y: np.ndarray) -> None:
        self.fmu.setReal(self.refs("r") + self.refs("y"), [*r, *y])

    def u(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.refs("u")))


@pytest.fixture(params=NAMES)
def name(request) -> str:
    return request.param


def plant_like(k: int) -> np.ndarray:
    """A measured trajectory that moves towards R (for open-loop sample tests)."""
    return Y0 + (R - Y0) * (1 - math.exp(-k / 40.0)) + 0.01 * math.sin(k / 7.0)


# ---------------------------------------------------------------------- the file


def test_fmpy_validate_reports_no_problems(controller_fmu, name):
    assert validate_fmu(str(controller_fmu(name))) == []


def test_fmi3_controller_fmu_validates(controller_fmu):
    path = controller_fmu("nnpid-ac", 3)
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as z:
        assert "binaries/x86_64-linux/NNPIDAC.so" in z.namelist()


def test_model_description_comes_from_the_law(controller_fmu, name):
    path = controller_fmu(name)
    md = fmpy.read_model_description(str(path))
    law = controller_law(name, seed=100)
    by_name = {v.name: v for v in md.modelVariables}
    assert md.coSimulation.modelIdentifier == name.upper().replace("-", "")
    assert md.modelExchange is None  # a sampled controller: Co-Simulation only
    assert float(md.defaultExperiment.stepSize) == law.sample_period == STEP
    expected = (
        ("r", "input", "rad"), ("y", "input", "rad"), ("u", "output", "V"),
        ("kp", "output", "V/rad"), ("ki", "output", "V/(rad.s)"), ("kd", "output", "V.s/rad"),
    )  # fmt: skip
    for base, causality, unit in expected:
        for j in range(4):
            v = by_name[f"{base}[{j + 1}]"]
            assert (v.causality, v.unit) == (causality, unit)
    taken = {"r", "y", "u", "kp", "ki", "kd", *law.diagnostics}
    for q in law.parameters:  # every setting, with its range
        v = by_name[parameter_name(q.name, taken)]
        assert v.causality == "parameter" and float(v.start) == q.value
        assert (v.min is None) == math.isinf(q.lower) and (v.max is None) == math.isinf(q.upper)
    # direct feedthrough, declared: u[j] depends on r[j] and y[j]
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    for unknown in md.outputs:
        if unknown.variable.name.startswith("u["):
            j = unknown.variable.name[2]
            deps = {d.name for d in unknown.dependencies}
            assert deps == {f"r[{j}]", f"y[{j}]"}
    assert index["r[1]"] < index["u[1]"]


def test_initial_weights_are_those_of_the_seed(controller_fmu):
    md = fmpy.read_model_description(str(controller_fmu("nnpid-ac")))
    w0 = [float(v.start) for v in md.modelVariables if v.name.startswith("w0[")]
    block = make_reference("nnpid-ac", seed=100)
    np.testing.assert_array_equal(w0, np.asarray(block.state["w"]).ravel())
    other = make_reference("nnpid-ac", seed=101)
    assert not np.array_equal(w0, np.asarray(other.state["w"]).ravel())
    limit = next(v for v in md.modelVariables if v.name == "weight_limit")
    assert float(limit.start) == WEIGHT_LIMIT


def test_table_names_a_pid_gain_setting_apart_from_the_gain_output():
    law = controller_law("pid")
    table = controller_table(law, "PID", WEIGHT_LIMIT)
    names = [v.name for v in table.variables]
    assert "kp[1]" in names and "kp_gain[1]" in names
    assert table.variable("kp[1]").causality == "output"
    assert table.variable("kp_gain[1]").causality == "parameter"


# ---------------------------------------------------------------------- semantics


def test_samples_equal_the_numpy_block_with_direct_feedthrough(controller_fmu, name, tmp_path):
    slave = Slave(controller_fmu(name), tmp_path).start()
    block = make_reference(name, seed=100)
    for k in range(300):
        y = plant_like(k)
        slave.set_inputs(R, y)
        u = slave.u()  # sample k's output, read before the step
        assert np.array_equal(slave.u(), u)  # reading twice changes nothing
        expected = block.step_control(R, y)
        np.testing.assert_allclose(u, expected, rtol=0, atol=1e-9)
        if k % 50 == 0:
            gains = slave.fmu.getReal(slave.refs("kp") + slave.refs("ki") + slave.refs("kd"))
            reference = [block.diagnostics[f"{g}[{j + 1}]"] for g in ("kp", "ki", "kd")
                         for j in range(4)]  # fmt: skip
            np.testing.assert_allclose(gains, reference, rtol=1e-9, atol=1e-9)
        slave.fmu.doStep(k * STEP, STEP)
        assert np.array_equal(slave.u(), u)  # after the step u holds sample k's value
    assert np.ptp(u) > 0 and np.all(np.abs(u) <= 5.0)
    slave.fmu.freeInstance()


def test_a_step_of_two_periods_commits_two_samples(controller_fmu, tmp_path):
    one = Slave(controller_fmu("nnpid-ac"), tmp_path / "a").start()
    two = Slave(controller_fmu("nnpid-ac"), tmp_path / "b").start()
    y = plant_like(5)
    for s in (one, two):
        s.set_inputs(R, y)
    one.fmu.doStep(0.0, STEP)
    one.fmu.doStep(STEP, STEP)
    two.fmu.doStep(0.0, 2 * STEP)
    np.testing.assert_array_equal(one.u(), two.u())


def test_a_step_that_is_not_whole_periods_is_refused(controller_fmu, tmp_path, capsys):
    slave = Slave(controller_fmu("nnpid-ac"), tmp_path).start()
    slave.set_inputs(R, Y0)
    before = slave.u()
    with pytest.raises(FMICallException):
        slave.fmu.doStep(0.0, 1.5 * STEP)
    message = capsys.readouterr().out
    assert "not a whole number of sample periods" in message and "ts = 0.001" in message
    assert np.array_equal(slave.u(), before)  # nothing committed
    slave.fmu.doStep(0.0, STEP)  # still usable, at the same time


def test_nan_inputs_are_refused(controller_fmu, name, tmp_path, capsys):
    slave = Slave(controller_fmu(name), tmp_path).start()
    slave.set_inputs(R, Y0)
    u = slave.u()
    with pytest.raises(FMICallException):
        slave.set_inputs(R, np.array([0.0, math.nan, 0.0, 0.0]))
    assert "y[2]" in capsys.readouterr().out
    assert np.array_equal(slave.u(), u)  # the old inputs were kept


def test_diverging_weights_are_reported_through_the_logger(controller_fmu, tmp_path, capsys):
    slave = Slave(controller_fmu("nnpid-ac"), tmp_path).start(weight_limit=1e-9)
    slave.set_inputs(R, Y0)
    with pytest.raises(FMICallException):
        slave.fmu.doStep(0.0, STEP)
    message = capsys.readouterr().out
    assert "weights diverged" in message and "weight_limit" in message and "joint" in message


def test_parameters_change_the_law_and_are_range_checked(controller_fmu, tmp_path, capsys):
    changed = Slave(controller_fmu("nnpid-ac"), tmp_path / "a").start(kappa=2.0, gamma=0.5)
    default = Slave(controller_fmu("nnpid-ac"), tmp_path / "c").start()
    block = make_reference("nnpid-ac", seed=100, kappa=2.0, gamma=0.5)
    for k in range(50):
        for s in (changed, default):
            s.set_inputs(R, plant_like(k))
        np.testing.assert_allclose(changed.u(), block.step_control(R, plant_like(k)), atol=1e-9)
        for s in (changed, default):
            s.fmu.doStep(k * STEP, STEP)
    assert np.abs(changed.u() - default.u()).max() > 1e-3  # the settings do change the law
    bad = Slave(controller_fmu("nnpid-ac"), tmp_path / "b")
    with pytest.raises(FMICallException):
        bad.fmu.setReal([bad.vr["mu"]], [3.0])
    assert "mu" in capsys.readouterr().out


def test_cli_refuses_an_unknown_controller_and_a_seed_without_one(capsys):
    assert main(["build-fmu", "--controller", "pdi"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'pdi'" in err and "nnpid-ac" in err
    assert main(["build-fmu", "--seed", "3"]) == 2
    assert "--controller" in capsys.readouterr().err


def test_cli_if_stale_keeps_an_up_to_date_controller_fmu(controller_fmu, capsys):
    path = controller_fmu("pid")
    mtime = path.stat().st_mtime_ns
    parser = argparse.ArgumentParser()
    build_fmu_command.add_arguments(parser)
    args = parser.parse_args(["--controller", "pid", "--out", str(path), "--if-stale"])
    assert build_fmu_command.run(args) == 0
    assert capsys.readouterr().out.strip() == str(path.resolve())
    assert path.stat().st_mtime_ns == mtime


def test_cli_progress_lines_name_each_stage():
    import io

    stream = io.StringIO()
    say = build_fmu_command._progress(0.0, stream)
    say("compiling 4 C files with gcc")
    line = stream.getvalue().strip()
    assert line.startswith("build-fmu [") and line.endswith("] compiling 4 C files with gcc")


@pytest.mark.parametrize("other", ["pid-tuned", "nnpid", "ckf-nnpid", "nnpid-ac-stroud"])
def test_every_other_registered_controller_exports(controller_fmu, other, tmp_path):
    path = controller_fmu(other)
    assert validate_fmu(str(path)) == []
    slave = Slave(path, tmp_path).start()
    block = make_reference(other, seed=100)
    for k in range(100):
        slave.set_inputs(R, plant_like(k))
        np.testing.assert_allclose(slave.u(), block.step_control(R, plant_like(k)), atol=1e-9)
        slave.fmu.doStep(k * STEP, STEP)
    slave.fmu.freeInstance()


def test_a_step_refused_for_diverged_weights_leaves_the_last_accepted_outputs(
    controller_fmu, tmp_path, capsys
):
    # the reference's weights under inputs held at (R, Y0): a limit that sample `refused`
    # is the first to pass
    block = make_reference("nnpid-ac", seed=100)
    largest = []
    for _ in range(12):
        block.step_control(R, Y0)
        largest.append(float(np.max(np.abs(block.state["w"]))))
    refused = next(k for k in range(3, 12) if largest[k] > max(largest[:k]))
    limit = (max(largest[:refused]) + largest[refused]) / 2
    limited = Slave(controller_fmu("nnpid-ac"), tmp_path / "a").start(weight_limit=limit)
    free = Slave(controller_fmu("nnpid-ac"), tmp_path / "b").start()
    md = limited.model_description
    outputs = [limited.vr[v.name] for v in md.modelVariables if v.causality == "output"]
    n_u = len(limited.refs("u"))
    assert outputs[:n_u] == limited.refs("u") and len(outputs) > n_u  # u, then diagnostics
    for s in (limited, free):
        s.set_inputs(R, Y0)  # held from here on
        for k in range(refused):
            s.fmu.doStep(k * STEP, STEP)
    accepted = np.array(limited.fmu.getReal(outputs))
    np.testing.assert_array_equal(accepted, free.fmu.getReal(outputs))
    with pytest.raises(FMICallException):
        limited.fmu.doStep(refused * STEP, STEP)
    assert f"weights diverged at sample {refused} " in capsys.readouterr().out
    # u and every diagnostic are still those of sample refused - 1 ...
    np.testing.assert_array_equal(limited.fmu.getReal(outputs), accepted)
    # ... not those of the refused sample, which the other instance committed
    free.fmu.doStep(refused * STEP, STEP)
    rejected = np.array(free.fmu.getReal(outputs))
    assert np.all(rejected[:n_u] != accepted[:n_u]) and np.any(rejected[n_u:] != accepted[n_u:])
    for s in (limited, free):
        s.fmu.freeInstance()
