"""Small FMUs the tests build themselves (C against fmpy's FMI headers, gcc).

- :data:`BALL2`: FMI 2.0 Model Exchange, a bouncing ball (state event), a tick counter
  (time event), a step event, Integer / Boolean inputs and outputs and a String output;
- :data:`TANK3`: FMI 3.0 Model Exchange and Co-Simulation, three first-order lags as one
  Float64 array state, array input and output, a threshold crossing (state event), a tick
  counter (time event), Int32 / Int64 / Boolean / Float32 variables and a String output;
- :data:`STAIR3`: FMI 3.0 ME and CS without continuous states: an Int32 output that a time
  event raises every second (as the Reference-FMU ``Stair``);
- :data:`SWITCH3`: FMI 3.0 ME, one state integrating 1 until a time event at ``t_switch``
  (0.25 s) and 0 after it, so that its value shows when the event was handled.

:func:`build_fmu` compiles a model into an ``.fmu``: the C file holds the model's real
functions, and every other FMI function of the version's header is generated as a stub
that returns ``fmi2Error`` / ``fmi3Error``.
"""

from .build import BALL2, STAIR3, SWITCH3, TANK3, TestModel, build_fmu

__all__ = ["BALL2", "STAIR3", "SWITCH3", "TANK3", "TestModel", "build_fmu"]
