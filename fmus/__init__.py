"""FMU generator: the CasADi plant as ``RobotArm4.fmu`` (FMI 2.0, Co-Simulation + Model Exchange).

- :mod:`~nnpid_cosim.fmus.variables`: the one variable table (XML, C header, test
  expectations);
- :mod:`~nnpid_cosim.fmus.generate`: CasADi code generation and the sources folder;
- :mod:`~nnpid_cosim.fmus.build`: gcc, zip, :func:`ensure_fmu`;
- ``c/``: the hand-written FMI 2.0 glue in C.

Examples
--------
>>> from nnpid_cosim.fmus import ensure_fmu
>>> path = ensure_fmu()          # doctest: +SKIP
"""

from .build import BuildError, build_fmu, default_fmu_path, ensure_fmu, is_stale
from .variables import MODEL_IDENTIFIER, SCHEME_CODES, VARIABLES, FmuVariable

__all__ = [
    "BuildError",
    "FmuVariable",
    "MODEL_IDENTIFIER",
    "SCHEME_CODES",
    "VARIABLES",
    "build_fmu",
    "default_fmu_path",
    "ensure_fmu",
    "is_stale",
]
