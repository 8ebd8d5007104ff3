"""fmpy's SSP runner (``fmpy.ssp.simulation.simulate_ssp``) on an exported closed loop.

The closed loop (reference, controller FMU, RobotArm4.fmu, zero disturbance) is exported by
``Diagram.to_ssp`` and run by fmpy's own runner. Its scheme (fmpy 0.3.32): every connector
starts at 0; per step each FMU gets its inputs from the connectors, steps and has its
outputs read, and only then are the connections applied (a Jacobi scheme). So the
controller's first sample sees r = y = 0, the plant's first step u = 0, and after that the
plant steps with the command held after the controller's step before. The plain fmpy loop
``PlainLoop.jacobi_from_zero`` makes the same calls: equal to 1e-12 rad (measured:
bit-identical). It is neither ``run_scenario`` nor the one-step-late loop of libcosim and
Ecos (their initialization hands q_0 and u_0 over before the first step).

The runner instantiates every FMU that is not FMI 1.0 as ``FMU2Slave``, so an SSP of FMI 3.0
FMUs cannot run in it: FMU2Slave looks for the FMI 2.0 binary folder (``Cannot find shared
library .../binaries/linux64/PID.so.``; FMI 3.0 puts it in ``binaries/x86_64-linux``). The
last test asserts that error.

0.5 s of scenario ``no-load`` (seed 100), for ``pid`` and ``nnpid-ac``.
"""

from __future__ import annotations

import numpy as np
import pytest
from cross_tool_helpers import Q_REF, PlainLoop, import_tool

from nnpid_cosim.blocks import Constant
from nnpid_cosim.blocks.fmu import FMUBlock
from nnpid_cosim.constants import STEP
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.diagram.ssp import fmpy_inputs

STEPS = 500
STOP = STEPS * STEP  # s
TOL = 1e-12  # rad


@pytest.fixture(scope="module")
def simulate_ssp():
    return import_tool("fmpy.ssp.simulation", "pip install fmpy").simulate_ssp


def closed_loop(controller, plant) -> Diagram:
    """The loop of test_cross_tool.py (a) as a Diagram of two FMUBlocks and two Constants."""
    d = Diagram(step=STEP)
    d.add("reference", Constant(Q_REF, unit="rad"))
    d.add("controller", FMUBlock(controller))
    d.add("arm", FMUBlock(plant))
    d.add("disturbance", Constant(np.zeros(4), unit="N m"))
    d.connect("reference.y", "controller.r")
    d.connect("arm.q", "controller.y")
    d.connect("controller.u", "arm.u")
    d.connect("disturbance.y", "arm.tau_d")
    return d


def run_runner(simulate_ssp, diagram: Diagram, folder) -> np.ndarray:
    """q (rad) after each step of fmpy's runner on ``diagram.to_ssp``, shape (STEPS, 4)."""
    path = diagram.to_ssp(folder / "loop.ssp", t_end=STOP)
    rows = simulate_ssp(str(path), stop_time=STOP, step_size=STEP, input=fmpy_inputs(diagram))
    np.testing.assert_allclose(rows["time"], np.arange(len(rows)) * STEP, rtol=0, atol=1e-12)
    return np.column_stack([rows[f"arm.q[{j}]"] for j in range(1, 5)])


@pytest.mark.parametrize("name", ["pid", "nnpid-ac"])
def test_fmpys_ssp_runner_is_the_plain_jacobi_loop_from_zero(
    simulate_ssp, name, controller_fmu, robot_arm_fmu, tmp_path
):
    ctl = controller_fmu(name)
    q = run_runner(simulate_ssp, closed_loop(ctl, robot_arm_fmu), tmp_path)
    assert q.shape == (STEPS, 4)
    jacobi = PlainLoop(ctl, robot_arm_fmu, tmp_path / "jacobi").jacobi_from_zero(STOP)
    np.testing.assert_allclose(q, jacobi, rtol=0, atol=TOL)
    # not the Gauss-Seidel loop (run_scenario's), nor the one-step-late one (libcosim, Ecos)
    for delay in (False, True):
        loop = PlainLoop(ctl, robot_arm_fmu, tmp_path / f"gs{delay}")
        gap = np.abs(q - loop.gauss_seidel(STEPS, delay=delay)[1:]).max()
        assert gap > 1e-4, (delay, gap)


def test_fmpys_ssp_runner_cannot_run_fmi3_fmus(
    simulate_ssp, controller_fmu, robot_arm_fmu3_scalars, tmp_path
):
    diagram = closed_loop(controller_fmu("pid", 3, scalars=True), robot_arm_fmu3_scalars)
    with pytest.raises(Exception, match=r"Cannot find shared library .*/binaries/linux64/PID\.so"):
        run_runner(simulate_ssp, diagram, tmp_path)
