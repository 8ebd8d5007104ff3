"""Ecos (``ecospy``): a controller FMU and RobotArm4.fmu in closed loop, FMI 2.0 and 3.0.

Ecos's ``fixed_step_algorithm`` steps every model instance (set its inputs, ``DoStep``, get
its outputs) and only then transfers the connections (a Jacobi scheme). Its initialization
transfers the connections while the instances are in initialization mode, so before the
first step the controller has seen r and y = q_0 and the plant holds u_0 (sample 0). From
then on the plant steps with the command that the controller held after its step before:
the loop is the plain fmpy loop with a one-step delay (``PlainLoop.gauss_seidel(delay=True)``,
the libcosim scheme too), and the runs are equal to 1e-12 rad (measured: bit-identical).

FMI 3.0 with scalar variables (``build-fmu --fmi-version 3 --scalars``) gives the same
closed loop as FMI 2.0. The FMI 3.0 arrays do not: Ecos (through fmi4c) passes one value per
value reference to ``fmi3GetFloat64`` / ``fmi3SetFloat64``, which the FMU refuses, and Ecos
ignores the refused status (``get_real`` returns whatever the buffer held) -- the last test
records that.

0.5 s of scenario ``no-load`` (seed 100), for ``pid`` and ``nnpid-ac``.
"""

from __future__ import annotations

import numpy as np
import pytest
from cross_tool_helpers import Q_REF, PlainLoop, import_tool

from nnpid_cosim.constants import STEP

STEPS = 500  # 0.5 s
TOL = 1e-12  # rad

INSTALL = "pip install ecospy (the test extra); its libecosc.so needs libtbb.so.12 (libtbb12)"


@pytest.fixture(scope="module")
def ecospy():
    return import_tool("ecospy", INSTALL)


def run_ecos(ecospy, controller, plant, steps: int) -> np.ndarray:
    """q (rad) at t_0 .. t_steps of the two FMUs connected in Ecos, shape (steps + 1, 4)."""
    ecospy.EcosLib.set_log_level("warn")
    q_names = [f"arm::q[{j}]" for j in range(1, 5)]
    with ecospy.EcosSimulationStructure() as structure:
        structure.add_model("controller", str(controller))
        structure.add_model("arm", str(plant))
        for j in range(1, 5):
            structure.make_real_connection(f"arm::q[{j}]", f"controller::y[{j}]")
            structure.make_real_connection(f"controller::u[{j}]", f"arm::u[{j}]")
        reference = {f"controller::r[{j + 1}]": float(Q_REF[j]) for j in range(4)}
        structure.add_parameter_set("reference", reference)
        with ecospy.EcosSimulation(structure=structure, step_size=STEP) as simulation:
            assert simulation.init(parameter_set="reference")
            rows = [[simulation.get_real(n) for n in q_names]]
            for _ in range(steps):
                simulation.step()
                rows.append([simulation.get_real(n) for n in q_names])
            np.testing.assert_allclose(simulation.get_time(), steps * STEP, rtol=1e-12)
            simulation.terminate()
    return np.array(rows)


@pytest.mark.parametrize("name", ["pid", "nnpid-ac"])
def test_ecos_fmi2_is_the_plain_loop_one_step_late(
    ecospy, name, controller_fmu, robot_arm_fmu, tmp_path
):
    q = run_ecos(ecospy, controller_fmu(name), robot_arm_fmu, STEPS)
    loop = PlainLoop(controller_fmu(name), robot_arm_fmu, tmp_path / "late")
    late = loop.gauss_seidel(STEPS, delay=True)
    np.testing.assert_allclose(q, late, rtol=0, atol=TOL)
    same_step = PlainLoop(controller_fmu(name), robot_arm_fmu, tmp_path / "gs")
    gap = np.abs(q - same_step.gauss_seidel(STEPS)).max()
    # the delay is real, and visible (measured: PID 4.7e-3 rad, NNPID-AC 3.2e-3)
    assert gap > 1e-4, gap


@pytest.mark.parametrize("name", ["pid", "nnpid-ac"])
def test_ecos_fmi3_scalars_give_the_fmi2_closed_loop(
    ecospy, name, controller_fmu, robot_arm_fmu, robot_arm_fmu3_scalars
):
    fmi3 = run_ecos(ecospy, controller_fmu(name, 3, scalars=True), robot_arm_fmu3_scalars, STEPS)
    fmi2 = run_ecos(ecospy, controller_fmu(name), robot_arm_fmu, STEPS)
    assert np.ptp(fmi2, axis=0).min() > 1e-3  # every joint moves
    np.testing.assert_allclose(fmi3, fmi2, rtol=0, atol=TOL)


def test_ecos_reads_and_writes_fmi3_arrays_wrongly_without_an_error(
    ecospy, controller_fmu, robot_arm_fmu
):
    """An FMI 3.0 array is one Ecos property (``controller::r``, no ``r[1]``) and Ecos passes
    one value for it: the FMU refuses every such get and set (``the value references hold 4
    values, nValues is 1``, in Ecos's debug log only), and Ecos returns a stale buffer."""
    values = {}
    for version in (2, 3):
        suffix = "[1]" if version == 2 else ""
        with ecospy.EcosSimulationStructure() as structure:
            structure.add_model("controller", str(controller_fmu("pid", version)))
            with ecospy.EcosSimulation(structure=structure, step_size=STEP) as simulation:
                assert simulation.init()
                simulation.set_real(f"controller::r{suffix}", 0.5)  # no error in either
                simulation.step(3)
                values[version] = [
                    simulation.get_real(f"controller::{n}{suffix}") for n in ("r", "kp", "u")
                ]
                if version == 3:
                    with pytest.raises(Exception, match=r"No real property controller::r\[1\]"):
                        simulation.get_real("controller::r[1]")
    r, kp, u = values[2]
    assert r == 0.5 and kp > 0 and u > 0  # FMI 2.0: set, and the command follows e = 0.5
    # FMI 3.0 arrays: r was not set and kp not read; what Ecos returns is whatever its buffer
    # held (measured: 0.0 in a fresh process, 5.0 after the FMI 2.0 run above read u = 5.0)
    assert values[3][0] != 0.5 and values[3][1] != kp
