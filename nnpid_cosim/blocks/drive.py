"""The motor drive: average model of a PWM H-bridge.

The project's arm plant (:class:`~nnpid_cosim.blocks.arm.ArmPlantBlock`, the RobotArm4 FMU)
already contains this map at its ``u`` input, so do **not** put a Drive in front of it. The
block is for diagrams with other plants (a python-control motor model in volts, a third-party
FMU whose input is the armature voltage) that should see the same actuator as the arm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from nnpid_cosim.constants import U_MAX

from ._util import check_width
from .base import Block, Port

__all__ = ["Drive", "DRIVE_MODES"]

#: Accepted values of ``Drive(mode=...)``.
DRIVE_MODES = ("bipolar", "unipolar")


class Drive(Block):
    """PWM H-bridge, averaged over a PWM period: command voltage in, armature voltage out.

    The controller commands ``u`` in [-u_max, u_max] V; the bridge switches the supply
    ``V_s`` with the duty cycle ``d = sat(u) / u_max`` and the motor sees the average
    ``V_a = d V_s`` (the PWM ripple is far above the mechanical bandwidth and is not
    modelled). The project's defaults are the paper's: ``u_max = 5 V``, ``V_s = 6 V``.

    Parameters
    ----------
    mode : {"bipolar", "unipolar"}
        ``"bipolar"``: four-quadrant bridge, the sign of ``u`` selects the direction,
        ``d`` in [-1, 1]. ``"unipolar"``: one direction only (the paper's 0-5 V command
        taken literally), ``d`` in [0, 1], negative commands give 0 V.
    supply : float
        Supply voltage V_s (V), > 0.
    command_limit : float
        Command magnitude u_max (V) that gives full duty, > 0.
    width : int
        Number of motors driven (4 for the arm).

    Ports
    -----
    in ``u`` [width] (V): command. out ``va`` [width] (V): average armature voltage;
    ``duty`` [width] (1): duty cycle d.

    States: none (direct feedthrough). Maths: bipolar ``V_a = (V_s/u_max) clip(u, -u_max,
    u_max)``; unipolar ``V_a = (V_s/u_max) clip(u, 0, u_max)``; ``d = V_a / V_s``.
    """

    direct_feedthrough = True

    def __init__(
        self,
        mode: str = "bipolar",
        *,
        supply: float = 6.0,
        command_limit: float = U_MAX,
        width: int = 1,
    ) -> None:
        if mode not in DRIVE_MODES:
            raise ValueError(f"Drive mode must be one of {DRIVE_MODES}, got {mode!r}")
        for name, value in (("supply", supply), ("command_limit", command_limit)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Drive {name} must be a number > 0 (V), got {value!r}")
        width = check_width(width, "Drive width")
        self.mode = mode
        self.supply = float(supply)
        self.command_limit = float(command_limit)
        self._low = -self.command_limit if mode == "bipolar" else 0.0
        self._gain = self.supply / self.command_limit
        self.input_ports = {"u": Port(width, "V", "command voltage")}
        self.output_ports = {
            "va": Port(width, "V", "average armature voltage"),
            "duty": Port(width, "1", "PWM duty cycle (signed in bipolar mode)"),
        }

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        va = self._gain * np.minimum(np.maximum(inputs["u"], self._low), self.command_limit)
        return {"va": va, "duty": va / self.supply}
