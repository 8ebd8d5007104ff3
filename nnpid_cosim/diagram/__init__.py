"""Block diagrams and the fixed-step co-simulation master.

Build a diagram like a Simulink model, then run it::

    from nnpid_cosim.blocks import Step, Sum, Gain, LinearPlant
    from nnpid_cosim.diagram import Diagram

    d = Diagram(step=1e-3)
    d.add("ref", Step(time=0.5, final=1.0))
    d.add("err", Sum("+-"))
    d.add("ctl", Gain(2.0))
    d.add("plant", LinearPlant(control.tf([1.0], [0.1, 1.0])))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "ctl.u")
    d.connect("ctl.y", "plant.u")
    result = d.run(2.0)
    result["plant.y"]          # numpy array, one value per sample time
    result.time                # t0 + k*h, k = 0..N

Semantics (the FMI 2.0 co-simulation contract, see :mod:`nnpid_cosim.blocks.base`):

- the master advances in fixed communication steps ``h``; sample ``k`` is at
  ``t_k = t0 + k*h`` (computed, never accumulated), ``k = 0..N`` with ``t_N = t_end``;
- at every ``t_k`` the blocks' ``outputs`` are evaluated in topological order of the
  direct-feedthrough edges (Gauss-Seidel: a feedthrough block sees its upstream blocks'
  outputs at the same ``t_k``); then every block is stepped over ``[t_k, t_k + h]`` with its
  inputs at ``t_k`` held (zero-order hold); nothing is stepped after ``t_N``;
- a block with ``sample_period = T = m*h`` is called only on its ticks (``k`` a multiple of
  ``m``), with ``step(t_k, T, inputs)``; between ticks its outputs are held;
- a non-finite value (NaN, Inf) arriving at an input the block consumes stops the run with
  :class:`NonFiniteSignalError` naming the block, the port, the source and the time; a
  check registered with :meth:`Diagram.watch` that reports a problem after a block's step
  (a controller's weights diverging) stops it with :class:`DivergenceError`; every other
  exception raised by a block is wrapped in :class:`SimulationError` with the block's name,
  the phase and the time. All three carry the partial result in ``.result`` and describe
  themselves as a plain dict with :meth:`SimulationError.to_dict` (for error records);
- ``terminate()`` is called on every initialised block, also when the run fails.

``Diagram.run(t_end, mode="accelerated")`` runs the same semantics as one compiled C loop
when every block has a symbolic (CasADi) form (:mod:`nnpid_cosim.diagram.accelerate`); a
diagram with a block that has none is refused with :class:`AccelerationError`. The default
``mode="auto"`` runs a diagram accelerated when it can, and in normal mode otherwise with one
:class:`NotAcceleratedWarning` naming the blocks. ``Diagram.run_batch(t_end, variants)``
runs variants of one structure (seeds, parameters) through one call of the compiled loop.

Before running, :meth:`Diagram.check` refuses an inconsistent diagram with a
:class:`DiagramError` listing every problem (unknown block or port, unconnected input, input
driven twice, mismatched widths or units, sample period not a multiple of the step, t_end not
a whole number of steps, algebraic loop). A block may help with its own ports: its
``port_hint(role, port) -> str | None`` (role ``"input"`` or ``"output"``, declared on
:class:`~nnpid_cosim.blocks.base.Block` with the other optional capabilities the master reads)
adds its text to the message about an unknown port (an FMU names the variables it has).
"""

from __future__ import annotations

from .compile import Connection
from .core import Diagram
from .errors import (
    AccelerationError,
    DiagramError,
    DivergenceError,
    NonFiniteOutputWarning,
    NonFiniteSignalError,
    NotAcceleratedWarning,
    SimulationError,
    WatchCheck,
)
from .result import SimulationResult
from .subsystem import Subsystem

__all__ = [
    "AccelerationError",
    "Connection",
    "Diagram",
    "DiagramError",
    "DivergenceError",
    "NonFiniteOutputWarning",
    "NonFiniteSignalError",
    "NotAcceleratedWarning",
    "SimulationError",
    "SimulationResult",
    "Subsystem",
    "WatchCheck",
]
