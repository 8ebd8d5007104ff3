"""Compile and pack ``RobotArm4.fmu``: generated sources, gcc, a deterministic zip.

The FMU holds

- ``modelDescription.xml`` (FMI 2.0, Model Exchange and Co-Simulation, modelIdentifier
  ``RobotArm4``);
- ``binaries/linux64/RobotArm4.so``, compiled with :data:`CFLAGS` against the FMI 2.0
  headers that fmpy ships (``fmpy/c-code``), linked against libm only; any compiler
  warning fails the build;
- ``sources/``: every C file needed to rebuild the binary on another platform, listed in
  the XML's ``<SourceFiles>`` (``fmpy compile RobotArm4.fmu`` rebuilds it).

:func:`ensure_fmu` builds when the FMU is missing or older than any file it is generated
from (this package, the plant package and the package version); nothing prebuilt is kept
in the repository.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nnpid_cosim
import nnpid_cosim.plants

from . import variables
from .generate import GLUE_DIR, GLUE_FILES, SOURCE_FILES, generate_sources

__all__ = [
    "BuildError",
    "CFLAGS",
    "LDFLAGS",
    "BINARY_DIR",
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
#: FMI 2.0 binary folder of this platform.
BINARY_DIR = "binaries/linux64"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class BuildError(RuntimeError):
    """The FMU could not be built (no compiler, a compiler error or warning)."""


def default_fmu_path() -> Path:
    """``fmus/build/RobotArm4.fmu`` beside the :mod:`nnpid_cosim.fmus` package (git-ignored)."""
    return Path(__file__).resolve().parent / "build" / f"{variables.MODEL_IDENTIFIER}.fmu"


def fmi_headers_dir() -> Path:
    """The folder with ``fmi2Functions.h`` (fmpy's ``c-code``)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise BuildError(f"the FMI 2.0 headers are missing from fmpy ({path})")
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


def compile_binary(sources: str | Path, output: str | Path, *, cc: str | None = None) -> Path:
    """Compile the FMU's ``sources/`` folder into a shared library.

    Parameters
    ----------
    sources : path-like
        Folder with the files written by :func:`~nnpid_cosim.fmus.generate.generate_sources`.
    output : path-like
        The ``.so`` to write.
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
        objects = [Path(tmp, Path(name).with_suffix(".o").name) for name in SOURCE_FILES]
        commands = [
            [compiler, *CFLAGS, *includes, "-c", str(sources / name), "-o", str(obj)]
            for name, obj in zip(SOURCE_FILES, objects, strict=True)
        ]
        with ThreadPoolExecutor(max_workers=len(commands)) as pool:
            for future in [pool.submit(_run, command) for command in commands]:
                future.result()
        _run([compiler, *LDFLAGS, *map(str, objects), "-o", str(output), "-lm"])
    return output


def _zip_entry(archive: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16
    archive.writestr(info, data)


def build_fmu(out: str | Path | None = None, *, cc: str | None = None) -> Path:
    """Generate, compile and pack ``RobotArm4.fmu``.

    Parameters
    ----------
    out : path-like, optional
        Where to write the FMU (default :func:`default_fmu_path`). The file is replaced
        atomically, so a concurrent reader never sees half an FMU.
    cc : str, optional
        C compiler (default ``$CC``, else gcc, else cc).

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
            f"build_fmu compiles the linux64 binary only (this is {sys.platform}); "
            "other platforms: rebuild from the FMU's sources/ (fmpy compile)"
        )
    out = Path(out) if out is not None else default_fmu_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    ident = variables.MODEL_IDENTIFIER
    with tempfile.TemporaryDirectory() as tmp:
        sources_dir = Path(tmp, "sources")
        generated = generate_sources(sources_dir)
        binary = compile_binary(sources_dir, Path(tmp, BINARY_DIR, f"{ident}.so"), cc=cc)
        partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
        try:
            with zipfile.ZipFile(partial, "w") as archive:
                _zip_entry(archive, "modelDescription.xml", generated.model_description.encode())
                _zip_entry(archive, f"{BINARY_DIR}/{ident}.so", binary.read_bytes(), 0o755)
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
    files = [*fmus_dir.glob("*.py"), *(GLUE_DIR / n for n in GLUE_FILES), *plants_dir.glob("*.py")]
    files.append(Path(nnpid_cosim.__file__).resolve())  # the version in generationTool
    return sorted(files)


def is_stale(path: str | Path) -> bool:
    """Whether the FMU at ``path`` is missing or older than one of :func:`model_sources`."""
    path = Path(path)
    if not path.is_file():
        return True
    built = path.stat().st_mtime
    return any(source.stat().st_mtime > built for source in model_sources())


def ensure_fmu(path: str | Path | None = None) -> Path:
    """The path of an up-to-date ``RobotArm4.fmu``, building it if missing or stale.

    Parameters
    ----------
    path : path-like, optional
        FMU location (default :func:`default_fmu_path`, ``fmus/build/RobotArm4.fmu``).

    Returns
    -------
    Path
        ``path``, now holding an FMU at least as new as its sources.
    """
    path = Path(path) if path is not None else default_fmu_path()
    if is_stale(path):
        build_fmu(path)
    return path
