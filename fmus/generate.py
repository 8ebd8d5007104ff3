"""Generate an FMU's C sources and ``modelDescription.xml``: a table, CasADi functions, glue.

An FMU of this package is an :class:`FmuRecipe`: a variable table
(:class:`~nnpid_cosim.fmus.table.ModelTable`), the CasADi functions its model file calls,
and the model file itself (``c/<model>_model.c``). The maths is not written twice:
CasADi's ``CodeGenerator`` emits plain C for the very functions the Python side uses. For
``RobotArm4`` (:func:`robotarm4_recipe`) they are

- ``arm_radau_substep(x, u, tau_d, p, h) -> (x_next, residual)``: one Radau IIA substep of
  the full model (Co-Simulation scheme 1, the default), from
  :func:`~nnpid_cosim.plants.stepping.substep_function`;
- ``arm_rk4_qs_substep``: one RK4 substep of the quasi-static reduced model (scheme 2);
- ``arm_rhs(x, u, tau_d, p) -> xdot``: the full model (Model Exchange, ``model = full``);
- ``arm_rhs_quasi_static`` and ``arm_quasi_static_current``: the reduced model and its
  algebraic current (Model Exchange, ``model = quasi-static``);
- ``arm_jacobian`` and ``arm_jacobian_quasi_static``: the Jacobians of the derivatives and
  outputs by the states and inputs (directional derivatives;
  :mod:`~nnpid_cosim.fmus.jacobians`).

The shared hand-written glue (``c/glue_core.c`` with ``c/fmi2_glue.c`` or ``c/fmi3_glue.c``,
and ``c/casadi_unit.c``) is copied beside them; the table writes ``model_variables.h`` and
the XML. The GUID (FMI 3.0: the instantiation token) is a hash of all of it, so a changed
model, table or glue gives a new GUID and an old XML cannot drive a new binary.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

import nnpid_cosim

from . import cheader, xml2, xml3
from .table import ModelTable

__all__ = [
    "FMI_VERSIONS",
    "GLUE_DIR",
    "FmuRecipe",
    "GeneratedSources",
    "generate_sources",
    "generation_tool",
    "guid_of",
    "robotarm4_recipe",
    "source_files",
]

#: Folder of the hand-written C glue and model files.
GLUE_DIR = Path(__file__).resolve().parent / "c"
#: FMI versions the generator writes.
FMI_VERSIONS = (2, 3)
_SHARED = ("glue_core.h", "glue_core.c", "casadi_unit.c")


@dataclass(frozen=True)
class FmuRecipe:
    """What makes one FMU.

    Attributes
    ----------
    table : ModelTable
        The variable table (XML, header, tests).
    functions : tuple of casadi.Function
        The functions the model file calls, by name.
    model_file : str
        The model's C file in :data:`GLUE_DIR`.
    """

    table: ModelTable
    functions: tuple[ca.Function, ...]
    model_file: str

    def with_workspace(self) -> FmuRecipe:
        """The recipe with the table's CasADi scratch sizes set from the functions."""
        sizes = tuple(
            max(getattr(f, attr)() for f in self.functions)
            for attr in ("sz_arg", "sz_res", "sz_iw", "sz_w")
        )
        table = dataclasses.replace(self.table, workspace=sizes)  # type: ignore[arg-type]
        return dataclasses.replace(self, table=table)


def robotarm4_recipe() -> FmuRecipe:
    """The plant FMU ``RobotArm4``: its table, the plant's CasADi functions, its model file."""
    from nnpid_cosim.plants.arm import shared_model
    from nnpid_cosim.plants.stepping import substep_function

    from .variables import NEWTON_ITERATIONS, jacobians, table

    model = shared_model()
    functions = (
        substep_function("radau5", NEWTON_ITERATIONS),
        substep_function("quasi-static", NEWTON_ITERATIONS),
        model.rhs,
        model.rhs_quasi_static,
        model.quasi_static_current,
        *(jacobian.function for jacobian in jacobians()),
    )
    return FmuRecipe(table(), functions, "robotarm4_model.c")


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
        The FMU's GUID (FMI 3.0 instantiation token).
    model_description : str
        The text of ``modelDescription.xml``.
    """

    directory: Path
    files: tuple[str, ...]
    guid: str
    model_description: str


def source_files(recipe: FmuRecipe, fmi_version: int) -> tuple[str, ...]:
    """The translation units to compile, in order (the API layer first)."""
    api = ("fmi2_glue.c",) if fmi_version == 2 else ("fmi3_glue.c", "fmi3_stubs.c")
    return (*api, "glue_core.c", recipe.model_file, "casadi_unit.c")


def _casadi_code(recipe: FmuRecipe) -> dict[str, str]:
    """CasADi-generated ``<basename>.c`` and ``.h`` as text."""
    base = recipe.table.casadi_basename
    generator = ca.CodeGenerator(f"{base}.c", {"with_header": True, "casadi_int": "int"})
    for function in recipe.functions:
        generator.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        generator.generate(tmp + "/")
        return {f"{base}.{ext}": Path(tmp, f"{base}.{ext}").read_text() for ext in ("c", "h")}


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


def _xml(table: ModelTable, guid: str, files: tuple[str, ...], fmi_version: int) -> str:
    if fmi_version == 2:
        return xml2.model_description_xml(table, guid, files, generation_tool())
    return xml3.model_description_xml(table, guid, generation_tool())


def generate_sources(
    directory: str | Path, recipe: FmuRecipe | None = None, fmi_version: int = 2
) -> GeneratedSources:
    """Write every C source of an FMU into ``directory`` and return the XML text.

    Parameters
    ----------
    directory : path-like
        Target folder (created if needed), normally the FMU's ``sources/``.
    recipe : FmuRecipe, optional
        The FMU (default :func:`robotarm4_recipe`).
    fmi_version : {2, 3}
        FMI version of the glue and the XML.

    Returns
    -------
    GeneratedSources
        Files written, GUID and the ``modelDescription.xml`` text.
    """
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    recipe = (recipe or robotarm4_recipe()).with_workspace()
    table = recipe.table
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = source_files(recipe, fmi_version)
    texts = _casadi_code(recipe)
    for name in {*_SHARED, *files[: files.index("glue_core.c")], recipe.model_file}:
        texts[name] = (GLUE_DIR / name).read_text()
    if fmi_version == 3:
        texts["buildDescription.xml"] = xml3.build_description_xml(table, files)
    # the GUID covers the maths, the glue and the variable table (header and XML without it)
    placeholder = "{GUID}"
    texts_for_guid = dict(texts)
    texts_for_guid[cheader.HEADER_NAME] = cheader.c_header(table, placeholder)
    texts_for_guid["modelDescription.xml"] = _xml(table, placeholder, files, fmi_version)
    guid = guid_of(texts_for_guid)
    texts[cheader.HEADER_NAME] = cheader.c_header(table, guid)
    for name, text in texts.items():
        (directory / name).write_text(text)
    xml = _xml(table, guid, files, fmi_version)
    return GeneratedSources(directory, tuple(sorted(texts)), guid, xml)
