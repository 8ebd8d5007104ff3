"""Blocks of the co-simulation diagram: the contract and the library.

The contract is :mod:`~nnpid_cosim.blocks.base`. The library:

- sources (:mod:`.sources`): :class:`Constant`, :class:`Step`, :class:`Pulse`,
  :class:`TorquePulse` (the joint-torque disturbance); waveforms (:mod:`.waveforms`):
  :class:`Sine`, :class:`Ramp`, :class:`Chirp`, :class:`RepeatingSequence`; references
  (:mod:`.references`): :class:`SineReference`, :class:`QuinticReference`;
  ``FromFile`` (:mod:`.from_file`, a CSV or Parquet file played back);
- routing (:mod:`.routing`): :class:`Mux`, :class:`Demux`, :class:`Selector`;
- signal blocks (:mod:`.signal`): :class:`Gain`, :class:`Sum`, :class:`Saturation`,
  :class:`UnitDelay`; :class:`UnitConversion` (:mod:`.conversion`, a Gain whose factor
  the unit checker knows);
- :class:`MeasurementNoise` (:mod:`.noise`), :class:`Drive` (:mod:`.drive`, the PWM
  H-bridge), :class:`Recorder` (:mod:`.recorder`);
- faults (:mod:`.faults`): :class:`SensorDropout`, :class:`StuckActuator`,
  :class:`PayloadChange`;
- plants: :class:`LinearPlant` (:mod:`.linear`, python-control, exact ZOH),
  :class:`FMUBlock` (:mod:`.fmu`, any FMI 2.0 or 3.0 FMU, co-simulation or model
  exchange, through fmpy) and
  ``ArmPlantBlock`` (:mod:`.arm`, the nonlinear CasADi arm; imported on first use because
  it loads CasADi);
- :func:`Controller` (:mod:`.controller`): a registered controller of
  :mod:`nnpid_cosim.controllers` by name, with checked overrides of its settings.
"""

from __future__ import annotations

from typing import Any

from .base import Block, BlockError, Port
from .conversion import UnitConversion
from .drive import DRIVE_MODES, Drive
from .faults import PayloadChange, SensorDropout, StuckActuator
from .linear import LinearPlant
from .noise import MeasurementNoise
from .recorder import Recorder
from .references import QuinticReference, SineReference
from .routing import Demux, Mux, Selector
from .signal import Gain, Saturation, Sum, UnitDelay
from .sources import Constant, Pulse, Step, TorquePulse
from .waveforms import Chirp, Ramp, RepeatingSequence, Sine

__all__ = [
    "LIBRARY",
    "ArmPlantBlock",
    "Block",
    "BlockError",
    "Chirp",
    "Constant",
    "Controller",
    "DRIVE_MODES",
    "Demux",
    "Drive",
    "FMUBlock",
    "FMUError",
    "FromFile",
    "Gain",
    "LinearPlant",
    "MeasurementNoise",
    "Mux",
    "PayloadChange",
    "Port",
    "Pulse",
    "QuinticReference",
    "Ramp",
    "Recorder",
    "RepeatingSequence",
    "Saturation",
    "Selector",
    "SensorDropout",
    "Sine",
    "SineReference",
    "Step",
    "StuckActuator",
    "Sum",
    "TorquePulse",
    "UnitConversion",
    "UnitDelay",
]

#: The library's block classes by name, in the order of this docstring (what the accelerated
#: mode lists as accepted, :data:`nnpid_cosim.diagram.symbolic.ACCELERATED_BLOCKS`).
LIBRARY = (
    "Constant", "Step", "Pulse", "TorquePulse", "Sine", "Ramp", "Chirp", "RepeatingSequence",
    "SineReference", "QuinticReference", "FromFile", "Mux", "Demux", "Selector", "Gain",
    "Sum", "Saturation", "UnitDelay", "UnitConversion", "MeasurementNoise", "Drive",
    "Recorder", "SensorDropout", "StuckActuator", "PayloadChange", "LinearPlant", "FMUBlock",
    "ArmPlantBlock",
)  # fmt: skip

_LAZY = {
    "ArmPlantBlock": ".arm",
    "Controller": ".controller",
    "FMUBlock": ".fmu",
    "FMUError": ".fmu",
    "FromFile": ".from_file",
}


def __getattr__(name: str) -> Any:
    """Import the plant blocks with heavy dependencies (CasADi, fmpy) on first use."""
    if name in _LAZY:
        import importlib

        module = importlib.import_module(_LAZY[name], __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
