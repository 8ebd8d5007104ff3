"""The run-time of a Co-Simulation FMU (FMI 2.0 or 3.0): the FMU integrates itself.

Calling sequence (FMI 3.0 names in brackets):

- initialize: instantiate; [structural parameters in Configuration Mode]; FMI 2.0
  ``fmi2SetupExperiment``; parameters; enter and exit Initialization Mode (the inputs'
  start values are the FMU's own); read the outputs;
- outputs(t, inputs): for an FMU with direct feedthrough set the inputs and read the
  outputs again;
- step(t, h, inputs): set the inputs, one ``fmi2DoStep`` [``fmi3DoStep``] from t to t + h,
  read the outputs. An FMI 3.0 FMU is instantiated without Event Mode, so it handles its
  events inside the step; one that asks to terminate the simulation raises FMUError.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .description import FMUPort
from .instance import FMUInstance

__all__ = ["CoSimulationRun", "start_instance"]


def start_instance(
    fmu: FMUInstance,
    t0: float,
    parameters: list[tuple[Any, Any]],
    tolerance: float | None,
) -> None:
    """Instantiate and set parameters up to (but not including) Initialization Mode."""
    fmu.open(t0)
    structural = [(v, x) for v, x in parameters if v.causality == "structuralParameter"]
    if structural:
        fmu.enter_configuration_mode(t0)
        for v, x in structural:
            fmu.set_value(v, x, t0)
        fmu.exit_configuration_mode(t0)
    fmu.setup_experiment(t0, tolerance)
    for v, x in parameters:
        if v.causality != "structuralParameter":
            fmu.set_value(v, x, t0)


class CoSimulationRun:
    """One run of a Co-Simulation FMU (see the module docstring)."""

    def __init__(
        self,
        fmu: FMUInstance,
        inputs: list[FMUPort],
        outputs: list[FMUPort],
        direct_feedthrough: bool,
    ) -> None:
        self.fmu = fmu
        self.in_groups = fmu.groups(inputs)
        self.out_groups = fmu.groups(outputs)
        self.direct_feedthrough = direct_feedthrough
        self.values: dict[str, np.ndarray] = {}

    def initialize(
        self, t0: float, parameters: list[tuple[Any, Any]], tolerance: float | None
    ) -> None:
        start_instance(self.fmu, t0, parameters, tolerance)
        self.fmu.enter_initialization_mode(t0, tolerance)
        self.fmu.exit_initialization_mode(t0)
        self.values = self.fmu.read(self.out_groups, t0)

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict:
        if self.direct_feedthrough and inputs is not None:
            self.fmu.write(self.in_groups, inputs, t)
            self.values = self.fmu.read(self.out_groups, t)
        return self.values

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        self.fmu.write(self.in_groups, inputs, t)
        self.fmu.do_step(t, h)
        self.values = self.fmu.read(self.out_groups, t + h)
