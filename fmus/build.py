"""Compile and pack an FMU (``RobotArm4.fmu`` by default): generated sources, gcc, a zip.

The FMU holds

- ``modelDescription.xml`` (FMI 2.0 or 3.0; Co-Simulation, and Model Exchange where the
  model has it);
- the binary ``binaries/linux64/<id>.so`` (FMI 2.0) or ``binaries/x86_64-linux/<id>.so``
  (FMI 3.0), compiled with :data:`CFLAGS` against the FMI headers that fmpy ships
  (``fmpy/c-code``), linked against libm only; any compiler warning fails the build;
- ``sources/``: every C file needed to rebuild the binary on another platform, listed in
  the XML's ``<SourceFiles>`` (FMI 2.0) or ``sources/buildDescription.xml`` (FMI 3.0).

Default location (:func:`default_fmu_path`): ``fmus/build/`` in a source checkout (an
editable install), else the user cache folder ``$NNPID_COSIM_CACHE/fmus`` or
``~/.cache/nnpid-cosim/fmus`` (never inside site-packages). FMI 3.0 FMUs go to a subfolder
``fmi3/`` with the same file name. :func:`ensure_fmu` builds when the FMU is missing or
older than any file it is generated from; nothing prebuilt is kept in the repository.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nnpid_cosim
import nnpid_cosim.plants
from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.plants.compiled import cache_dir

from . import variables
from .generate import GLUE_DIR, FmuRecipe, generate_sources, robotarm4_recipe, source_files

__all__ = [
    "BuildError",
    "CFLAGS",
    "LDFLAGS",
    "BINARY_DIR",
    "BINARY_DIRS",
    "default_fmu_dir",
    "build_fmu",
    "compile_binary",
    "default_fmu_path",
    "ensure_fmu",
    "fmi_headers_dir",
    "is_stale",
    "model_sources",
]

#: Compiler flags of every translation unit (warnings are errors).
CFLAGS = (
    "-O2",
    "-std=c99",
    "-fPIC",
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Werror",
)
#: Link flags: a shared library that may not leave symbols undefined, with libm.
LDFLAGS = ("-shared", "-fPIC", "-Wl,-z,defs")
#: Binary folder of this platform per FMI version.
BINARY_DIRS = {2: "binaries/linux64", 3: "binaries/x86_64-linux"}
#: FMI 2.0 binary folder of this platform.
BINARY_DIR = BINARY_DIRS[2]
#: A progress callback: receives one line of text per stage.
Progress = Callable[[str], None]
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class BuildError(NnpidCosimError, RuntimeError):
    """The FMU could not be built (no compiler, a compiler error or warning)."""


def default_fmu_dir() -> Path:
    """Where FMUs are built by default.

    ``fmus/build`` beside the package in a source checkout (the repository's
    ``pyproject.toml`` is next to ``fmus/``; git-ignored), else ``<cache>/fmus`` with the
    cache folder of the compiled code (``$NNPID_COSIM_CACHE``, default
    ``~/.cache/nnpid-cosim``): a non-editable install never writes into site-packages.
    """
    here = Path(__file__).resolve().parent
    if (here.parent / "pyproject.toml").is_file() and here.name == "fmus":
        return here / "build"
    return cache_dir() / "fmus"


def default_fmu_path(
    model_identifier: str | None = None, fmi_version: int = 2, *, scalars: bool = False
) -> Path:
    """Default path of an FMU: ``<default_fmu_dir>/[fmi3/ | fmi3-scalars/]<id>.fmu``."""
    name = f"{model_identifier or variables.MODEL_IDENTIFIER}.fmu"
    folder = default_fmu_dir()
    if fmi_version == 2:
        return folder / name
    return folder / (f"fmi{fmi_version}-scalars" if scalars else f"fmi{fmi_version}") / name


def fmi_headers_dir() -> Path:
    """The folder with ``fmi2Functions.h`` and ``fmi3Functions.h`` (fmpy's ``c-code``)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    for header in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (path / header).is_file():
            raise BuildError(f"the FMI header {header} is missing from fmpy ({path})")
    return path


def _compiler(cc: str | None) -> str:
    for candidate in (cc, os.environ.get("CC"), "gcc", "cc"):
        if candidate and shutil.which(candidate):
            return candidate
    raise BuildError("no C compiler found (tried the cc argument, $CC, gcc, cc); install gcc")


def _run(command: list[str]) -> None:
    result = subprocess.run(command, capture_output=True, text=True)
    output = (result.stdout + result.stderr).strip()
    if result.returncode != 0 or output:
        raise BuildError(
            f"{' '.join(command)}\nfailed (exit status {result.returncode}); the FMU must "
            f"build without warnings:\n{output[-4000:]}"
        )


def compile_binary(
    sources: str | Path,
    output: str | Path,
    *,
    units: Sequence[str],
    cc: str | None = None,
) -> Path:
    """Compile the FMU's ``sources/`` folder into a shared library.

    Parameters
    ----------
    sources : path-like
        Folder with the files written by :func:`~nnpid_cosim.fmus.generate.generate_sources`.
    output : path-like
        The ``.so`` to write.
    units : sequence of str
        The translation units to compile (:func:`~nnpid_cosim.fmus.generate.source_files`).
    cc : str, optional
        C compiler (default ``$CC``, else gcc, else cc).

    Raises
    ------
    BuildError
        If the compiler is missing, fails, or prints anything (a warning).
    """
    sources, output = Path(sources), Path(output)
    compiler = _compiler(cc)
    includes = [f"-I{fmi_headers_dir()}", f"-I{sources}"]
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        objects = [Path(tmp, Path(name).with_suffix(".o").name) for name in units]
        commands = [
            [compiler, *CFLAGS, *includes, "-c", str(sources / name), "-o", str(obj)]
            for name, obj in zip(units, objects, strict=True)
        ]
        with ThreadPoolExecutor(max_workers=min(2, len(commands))) as pool:
            for future in [pool.submit(_run, command) for command in commands]:
                future.result()
        _run([compiler, *LDFLAGS, *map(str, objects), "-o", str(output), "-lm"])
    return output


def _zip_entry(archive: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16
    archive.writestr(info, data)


def build_fmu(
    out: str | Path | None = None,
    *,
    cc: str | None = None,
    fmi_version: int = 2,
    recipe: FmuRecipe | None = None,
    progress: Progress | None = None,
    scalars: bool = False,
) -> Path:
    """Generate, compile and pack an FMU (default ``RobotArm4.fmu``, FMI 2.0).

    Parameters
    ----------
    out : path-like, optional
        Where to write the FMU (default :func:`default_fmu_path`). The file is replaced
        atomically, so a concurrent reader never sees half an FMU.
    cc : str, optional
        C compiler (default ``$CC``, else gcc, else cc).
    fmi_version : {2, 3}
        FMI version of the FMU (3: arrays, ``binaries/x86_64-linux``).
    recipe : FmuRecipe, optional
        The model (default :func:`~nnpid_cosim.fmus.generate.robotarm4_recipe`; controller
        FMUs: :func:`~nnpid_cosim.fmus.controller.controller_recipe`).
    progress : callable, optional
        Called with one line of text at each stage (generate, compile, pack).
    scalars : bool
        FMI 3.0 only: every variable a scalar with its FMI 2.0 name (``u[1]`` .. ``u[4]``)
        instead of the arrays (``u``), for importers that map only scalars (PathSim,
        Ecos, fmpy's container FMU). Default output folder ``fmi3-scalars/``.

    Returns
    -------
    Path
        The FMU's path.

    Raises
    ------
    BuildError
        If compiling fails or warns.
    """
    if sys.platform != "linux":
        raise BuildError(
            f"build_fmu compiles the Linux x86-64 binary only (this is {sys.platform}); "
            "other platforms: rebuild from the FMU's sources/ (fmpy compile)"
        )
    if fmi_version not in BINARY_DIRS:
        raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    if scalars and fmi_version != 3:
        raise ValueError(
            "scalars=True applies to FMI 3.0 (FMI 2.0 variables are always scalars); "
            f"got fmi_version={fmi_version!r}"
        )
    say = progress or (lambda text: None)
    if recipe is None:
        say("generating C from the CasADi plant")
        recipe = robotarm4_recipe()
    if scalars:
        scalar_table = dataclasses.replace(recipe.table, fmi3_scalars=True)
        recipe = dataclasses.replace(recipe, table=scalar_table)
    ident = recipe.table.model_identifier
    out = Path(out) if out is not None else default_fmu_path(ident, fmi_version, scalars=scalars)
    out.parent.mkdir(parents=True, exist_ok=True)
    binary_dir = BINARY_DIRS[fmi_version]
    with tempfile.TemporaryDirectory() as tmp:
        sources_dir = Path(tmp, "sources")
        say(f"writing the sources of {ident} (FMI {fmi_version}.0; CasADi code generation)")
        generated = generate_sources(sources_dir, recipe, fmi_version)
        units = source_files(recipe, fmi_version)
        say(f"compiling {len(units)} C files with {_compiler(cc)}")
        binary = compile_binary(
            sources_dir, Path(tmp, binary_dir, f"{ident}.so"), units=units, cc=cc
        )
        say(f"packing {out.name}")
        partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
        try:
            with zipfile.ZipFile(partial, "w") as archive:
                _zip_entry(archive, "modelDescription.xml", generated.model_description.encode())
                _zip_entry(archive, f"{binary_dir}/{ident}.so", binary.read_bytes(), 0o755)
                for name in generated.files:
                    _zip_entry(archive, f"sources/{name}", (sources_dir / name).read_bytes())
            os.replace(partial, out)
        finally:
            partial.unlink(missing_ok=True)
    return out


def model_sources() -> list[Path]:
    """Every file the FMU is generated from: this package, its C glue, the plant package."""
    fmus_dir = Path(__file__).resolve().parent
    plants_dir = Path(nnpid_cosim.plants.__file__).resolve().parent
    glue = [*GLUE_DIR.glob("*.c"), *GLUE_DIR.glob("*.h")]
    files = [*fmus_dir.glob("*.py"), *glue, *plants_dir.glob("*.py")]
    files.append(Path(nnpid_cosim.__file__).resolve())  # the version in generationTool
    return sorted(files)


def is_stale(path: str | Path) -> bool:
    """Whether the FMU at ``path`` is missing or older than one of :func:`model_sources`."""
    path = Path(path)
    if not path.is_file():
        return True
    built = path.stat().st_mtime
    return any(source.stat().st_mtime > built for source in model_sources())


def ensure_fmu(
    path: str | Path | None = None, *, fmi_version: int = 2, progress: Progress | None = None
) -> Path:
    """The path of an up-to-date ``RobotArm4.fmu``, building it if missing or stale.

    Parameters
    ----------
    path : path-like, optional
        FMU location (default :func:`default_fmu_path`).
    fmi_version : {2, 3}
        FMI version to build when it must be built.
    progress : callable, optional
        Progress callback of :func:`build_fmu`.

    Returns
    -------
    Path
        ``path``, now holding an FMU at least as new as its sources.
    """
    path = Path(path) if path is not None else default_fmu_path(fmi_version=fmi_version)
    if is_stale(path):
        build_fmu(path, fmi_version=fmi_version, progress=progress)
    return path
