"""Generate the FMU's C sources and ``modelDescription.xml`` from the CasADi plant.

The maths is not written twice: CasADi's ``CodeGenerator`` emits plain C for the very
functions the analytical plant uses (:mod:`nnpid_cosim.plants`):

- ``arm_radau_substep(x, u, tau_d, p, h) -> (x_next, residual)``: one Radau IIA substep
  of the full model (scheme 1, the default), with :data:`NEWTON_ITERATIONS` Newton
  iterations, from :func:`~nnpid_cosim.plants.stepping.substep_function`;
- ``arm_rk4_qs_substep(x, u, tau_d, p, h) -> (x_next, residual)``: one RK4 substep of the
  quasi-static reduced model (scheme 2);
- ``arm_rhs(x, u, tau_d, p) -> xdot``: the full model for Model Exchange, from
  :attr:`~nnpid_cosim.plants.arm.ArmModel.rhs`.

The hand-written FMI 2.0 glue (``c/fmi2_glue.c``, ``c/casadi_unit.c``) is copied beside
them, and the variable table (:mod:`nnpid_cosim.fmus.variables`) writes the header
``RobotArm4_variables.h`` and ``modelDescription.xml``. The GUID is a hash of all of it, so
a changed model, table or glue gives a new GUID and an old XML cannot drive a new binary.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

import nnpid_cosim
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.stepping import substep_function

from . import variables
from .variables import NEWTON_ITERATIONS

__all__ = [
    "CASADI_BASENAME",
    "GLUE_DIR",
    "GLUE_FILES",
    "HEADER_NAME",
    "NEWTON_ITERATIONS",
    "SOURCE_FILES",
    "GeneratedSources",
    "casadi_functions",
    "generate_sources",
    "guid_of",
]

#: Base name of the CasADi-generated C file and header.
CASADI_BASENAME = "arm_casadi"
#: Name of the generated variable header.
HEADER_NAME = f"{variables.MODEL_IDENTIFIER}_variables.h"
#: Folder of the hand-written C glue.
GLUE_DIR = Path(__file__).resolve().parent / "c"
#: Hand-written C files copied into ``sources/``.
GLUE_FILES = ("fmi2_glue.c", "casadi_unit.c")
#: Translation units to compile (``arm_casadi.c`` is included by ``casadi_unit.c``).
SOURCE_FILES = ("fmi2_glue.c", "casadi_unit.c")
#: Function names the glue calls, in the order of :func:`casadi_functions`.
FUNCTION_NAMES = ("arm_radau_substep", "arm_rk4_qs_substep", "arm_rhs")


@dataclass(frozen=True)
class GeneratedSources:
    """What :func:`generate_sources` wrote.

    Attributes
    ----------
    directory : Path
        The ``sources/`` folder.
    files : tuple of str
        Every file written there (names relative to ``directory``).
    guid : str
        The FMU's GUID.
    model_description : str
        The text of ``modelDescription.xml``.
    """

    directory: Path
    files: tuple[str, ...]
    guid: str
    model_description: str


def casadi_functions() -> tuple[ca.Function, ...]:
    """The plant's CasADi functions the FMU is generated from (see the module docstring)."""
    functions = (
        substep_function("radau5", NEWTON_ITERATIONS),
        substep_function("quasi-static", NEWTON_ITERATIONS),
        shared_model().rhs,
    )
    names = tuple(f.name() for f in functions)
    if names != FUNCTION_NAMES:  # the glue calls these names
        raise RuntimeError(f"the plant's functions are {names}, the glue expects {FUNCTION_NAMES}")
    return functions


def _casadi_code() -> dict[str, str]:
    """CasADi-generated ``arm_casadi.c`` and ``arm_casadi.h`` as text."""
    generator = ca.CodeGenerator(f"{CASADI_BASENAME}.c", {"with_header": True, "casadi_int": "int"})
    for function in casadi_functions():
        generator.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        generator.generate(tmp + "/")
        return {
            f"{CASADI_BASENAME}.c": Path(tmp, f"{CASADI_BASENAME}.c").read_text(),
            f"{CASADI_BASENAME}.h": Path(tmp, f"{CASADI_BASENAME}.h").read_text(),
        }


def guid_of(texts: dict[str, str]) -> str:
    """A GUID ``{8-4-4-4-12}`` from the SHA-256 of named texts (order-independent)."""
    digest = hashlib.sha256()
    for name in sorted(texts):
        digest.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    h = digest.hexdigest()
    return f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"


def generation_tool() -> str:
    """The ``generationTool`` text: package and CasADi versions."""
    return f"nnpid-cosim {nnpid_cosim.__version__} (CasADi {ca.__version__} CodeGenerator)"


def generate_sources(directory: str | Path) -> GeneratedSources:
    """Write every C source of the FMU into ``directory`` and return the XML text.

    Parameters
    ----------
    directory : path-like
        Target folder (created if needed), normally the FMU's ``sources/``.

    Returns
    -------
    GeneratedSources
        Files written, GUID and the ``modelDescription.xml`` text.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    texts = _casadi_code()
    for name in GLUE_FILES:
        texts[name] = (GLUE_DIR / name).read_text()
    # the GUID covers the maths, the glue and the variable table (header and XML without it)
    placeholder = "{GUID}"
    tool = generation_tool()
    texts_for_guid = dict(texts)
    texts_for_guid[HEADER_NAME] = variables.c_header(placeholder)
    texts_for_guid["modelDescription.xml"] = variables.model_description_xml(
        placeholder, SOURCE_FILES, tool
    )
    guid = guid_of(texts_for_guid)
    texts[HEADER_NAME] = variables.c_header(guid)
    for name, text in texts.items():
        (directory / name).write_text(text)
    xml = variables.model_description_xml(guid, SOURCE_FILES, tool)
    return GeneratedSources(directory, tuple(sorted(texts)), guid, xml)
