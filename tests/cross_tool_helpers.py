"""Helpers of the cross-tool tests (not a test module): plain fmpy loops that copy a tool's scheme.

A co-simulation tool runs a controller FMU and ``RobotArm4.fmu`` in closed loop with its own
master algorithm. Each test compares the tool's run with a plain loop of two fmpy slaves that
performs the same calls in the same order (:class:`PlainLoop`):

- :meth:`PlainLoop.gauss_seidel`: set r, y; get u (sample k, direct feedthrough); set u;
  step both. With ``delay=True`` the plant gets the command held after the controller's
  step before (libcosim, Ecos: every FMU steps, then the outputs are transferred);
- :meth:`PlainLoop.jacobi_from_zero`: fmpy's SSP runner, whose connectors start at 0 and are
  transferred after every FMU has stepped.

The same FMU binaries, the same inputs in the same order: the runs agree to rounding, in
practice bit for bit.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from nnpid_cosim.constants import STEP
from nnpid_cosim.experiments.scenarios import get_scenario

__all__ = ["Q_REF", "SCENARIO", "SEED", "PlainLoop", "import_tool"]

SCENARIO = "no-load"
SEED = 100
#: the reference pose of scenario ``no-load`` (rad)
Q_REF = np.array(get_scenario(SCENARIO).q_ref)


def import_tool(module: str, install: str) -> ModuleType:
    """``module`` imported, or the test skipped with the reason.

    ``pytest.importorskip`` catches only ImportError; a tool with a native library (ecospy's
    ``libecosc.so`` needs ``libtbb.so.12``) raises OSError when a shared library is missing.
    Both skip with the error's text and what installs the tool (``install``).
    """
    try:
        return importlib.import_module(module)
    except (ImportError, OSError) as error:
        pytest.skip(f"{module} is not usable ({type(error).__name__}: {error}); {install}")


class PlainLoop:
    """A controller FMU and ``RobotArm4.fmu`` as two fmpy slaves (FMI 2.0, or 3.0 scalars).

    Parameters
    ----------
    controller, plant : Path
        The two FMUs; an FMI 3.0 pair must use the scalar names (``--scalars``).
    folder : Path
        Where the FMUs are extracted.
    """

    def __init__(self, controller: Path, plant: Path, folder: Path) -> None:
        self.ctl, self.vc = self._open(controller, folder / "controller")
        self.arm, self.va = self._open(plant, folder / "arm")

    def _open(self, path: Path, folder: Path):
        import fmpy

        unzipped = fmpy.extract(str(path), str(folder))
        md = fmpy.read_model_description(unzipped)
        kwargs = dict(
            guid=md.guid, unzipDirectory=unzipped,
            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=folder.name,
        )  # fmt: skip
        if md.fmiVersion.startswith("3"):
            from fmpy.fmi3 import FMU3Slave

            fmu = FMU3Slave(**kwargs)
            fmu.instantiate()
            fmu.enterInitializationMode(startTime=0.0)
            fmu.get, fmu.set = fmu.getFloat64, fmu.setFloat64
        else:
            from fmpy.fmi2 import FMU2Slave

            fmu = FMU2Slave(**kwargs)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.get, fmu.set = fmu.getReal, fmu.setReal
        fmu.exitInitializationMode()
        return fmu, {v.name: v.valueReference for v in md.modelVariables}

    @staticmethod
    def refs(vr: dict[str, int], base: str) -> list[int]:
        """The value references of ``base[1]`` .. ``base[4]``."""
        return [vr[f"{base}[{j + 1}]"] for j in range(4)]

    def gauss_seidel(
        self, steps: int, delay: bool = False, times: np.ndarray | None = None
    ) -> np.ndarray:
        """q (rad) at t_0 .. t_steps, shape (steps + 1, 4).

        Per step k: set r = Q_REF, y = q_k; get u_k (sample k); set the plant's u to u_k, or
        with ``delay`` to the command held after the controller's step k - 1 (u_0 at k = 0);
        step both from t_k by h_k. Without ``times`` t_k = k STEP and h_k = STEP; with them
        (s, steps + 1 values) h_k = t_k+1 - t_k, as libcosim computes the step from its
        integer-nanosecond clock (it differs from STEP by a few ulps).
        """
        ctl, arm, vc, va = self.ctl, self.arm, self.vc, self.va
        q = arm.get(self.refs(va, "q"))
        rows, held = [q], None
        for k in range(steps):
            ctl.set(self.refs(vc, "r") + self.refs(vc, "y"), [*Q_REF, *q])
            u = ctl.get(self.refs(vc, "u"))  # sample k (direct feedthrough)
            arm.set(self.refs(va, "u"), held if delay and held is not None else u)
            t, h = (k * STEP, STEP) if times is None else (times[k], times[k + 1] - times[k])
            ctl.doStep(t, h)
            arm.doStep(t, h)
            held = ctl.get(self.refs(vc, "u"))  # held after the step
            q = arm.get(self.refs(va, "q"))
            rows.append(q)
        return np.array(rows)

    def jacobi_from_zero(self, stop_time: float, step: float = STEP) -> np.ndarray:
        """q (rad) after each step, the scheme of ``fmpy.ssp.simulation.simulate_ssp``.

        Every connector starts at 0: the controller's first sample sees r = y = 0 and the
        plant's first step u = 0. Per step each FMU gets its inputs from the connectors,
        steps, and its outputs are read; then the connections are applied (r = Q_REF from
        the system input, y = q_k+1, u = the command held after the controller's step).
        Time advances as the runner's does (``t += step`` while ``t < stop_time``).
        """
        ctl, arm, vc, va = self.ctl, self.arm, self.vc, self.va
        r, y, u = np.zeros(4), np.zeros(4), np.zeros(4)
        rows, t = [], 0.0
        while t < stop_time:
            ctl.set(self.refs(vc, "r") + self.refs(vc, "y"), [*r, *y])
            ctl.doStep(t, step)
            held = ctl.get(self.refs(vc, "u"))
            arm.set(self.refs(va, "u") + self.refs(va, "tau_d"), [*u, 0.0, 0.0, 0.0, 0.0])
            arm.doStep(t, step)
            q = arm.get(self.refs(va, "q"))
            r, y, u = Q_REF, np.array(q), np.array(held)
            rows.append(q)
            t += step
        return np.array(rows)
