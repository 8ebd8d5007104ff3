"""FMU generator: CasADi models as FMUs (FMI 2.0 or 3.0; Co-Simulation, Model Exchange).

One FMU = one variable table + CasADi functions + a small model file over shared glue:

- :mod:`~nnpid_cosim.fmus.table`: the generic variable table; :mod:`~nnpid_cosim.fmus.xml2`,
  :mod:`~nnpid_cosim.fmus.xml3` and :mod:`~nnpid_cosim.fmus.cheader` write the XML and the C
  header from it;
- :mod:`~nnpid_cosim.fmus.variables`: the table of the plant ``RobotArm4``;
- :mod:`~nnpid_cosim.fmus.controller`: controller FMUs from the controllers' CasADi laws;
- :mod:`~nnpid_cosim.fmus.jacobians`: the CasADi Jacobians of the directional derivatives
  and of ``<ModelStructure>``;
- :mod:`~nnpid_cosim.fmus.generate`: CasADi code generation and the sources folder;
- :mod:`~nnpid_cosim.fmus.build`: gcc, zip, :func:`ensure_fmu`;
- ``c/``: the hand-written C: the shared glue (``glue_core.c``, ``fmi2_glue.c``,
  ``fmi3_glue.c``, ``casadi_unit.c``) and the model files.

Examples
--------
>>> from nnpid_cosim.fmus import ensure_fmu
>>> path = ensure_fmu()          # doctest: +SKIP
"""

from pathlib import Path

from nnpid_cosim.blocks.missing_files import register_builder

from .build import BuildError, build_fmu, default_fmu_dir, default_fmu_path, ensure_fmu, is_stale
from .table import FmuVariable, ModelTable
from .variables import MODEL_CODES, MODEL_IDENTIFIER, SCHEME_CODES, VARIABLES

__all__ = [
    "BuildError",
    "FmuVariable",
    "MODEL_CODES",
    "MODEL_IDENTIFIER",
    "ModelTable",
    "SCHEME_CODES",
    "VARIABLES",
    "build_fmu",
    "default_fmu_dir",
    "default_fmu_path",
    "build_missing_default",
    "ensure_fmu",
    "is_stale",
]


def build_missing_default(path: Path) -> Path | None:
    """The project's RobotArm4.fmu (FMI 2.0 or 3.0) built by :func:`ensure_fmu` when ``path``
    is its default path (:func:`default_fmu_path`), else None: the builder of a missing FMU
    that this package registers for FMUBlock (:mod:`nnpid_cosim.blocks.missing_files`)."""
    target = Path(path).resolve()
    if target == Path(default_fmu_path()).resolve():
        return Path(ensure_fmu())
    if target == Path(default_fmu_path(fmi_version=3)).resolve():
        return Path(ensure_fmu(fmi_version=3))
    return None


register_builder(build_missing_default)
