"""FMUBlock: any FMI 2.0 or 3.0 FMU, Co-Simulation or Model Exchange, as a block (fmpy).

The package, one job per module:

- :mod:`.archive`: archive safety (zip slip, symbolic links, no model description, no
  binary for this platform), checked before anything is extracted;
- :mod:`.description`: model-description mapping (which variables become which ports:
  Real/Float, Integer, Boolean and Enumeration variables, FMI 2.0 vectors ``u[1]..u[n]``,
  FMI 3.0 arrays; String, Binary and Clock variables listed as unmapped);
- :mod:`.parameters`: settable parameters, their types and ranges;
- :mod:`.instance`: one live instance, FMI 2.0 or 3.0, every call guarded;
- :mod:`.cosim` and :mod:`.modelexchange`: the run-times of the two interfaces (the
  standard's Model Exchange algorithm with time, state and step events);
- :mod:`.solvers`: CVODE (fmpy's SUNDIALS) and scipy BDF/Radau with root finding;
- :mod:`.block`: :class:`FMUBlock` itself.

A call that returns discard, error or fatal raises :class:`FMUError` with the FMI function,
the status, the simulation time and what the FMU logged. Hostile files are refused at
construction with an :class:`FMUError` saying what is wrong, before anything is extracted.
Parameter values outside the model description's ``min``/``max`` are refused, naming the
accepted range.
"""

from .archive import check_fmu_archive
from .block import INTERFACES, FMUBlock
from .description import FMUPort, has_feedthrough
from .errors import FMUError
from .solvers import SOLVERS

# the name the tests of the single-module version used
_has_feedthrough = has_feedthrough

__all__ = ["FMUBlock", "FMUError", "FMUPort", "INTERFACES", "SOLVERS", "check_fmu_archive"]
