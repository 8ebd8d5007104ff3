"""Archive safety: refuse a hostile ``.fmu`` file before anything is extracted or loaded.

An FMU is a zip archive with ``modelDescription.xml`` at its root and one shared library
per platform and model identifier (FMI 2.0: ``binaries/linux64/<id>.so``; FMI 3.0:
``binaries/x86_64-linux/<id>.so``). :func:`check_fmu_archive` reads only the archive's
directory and refuses members that would land outside the extraction folder (``..``
components, absolute paths, drive letters, backslashes, symbolic links: fmpy's own
extraction refuses absolute paths and drive letters but lets ``zipfile`` silently rename
``../`` members). :func:`read_fmi_version` reads the ``fmiVersion`` attribute with a clear
error for malformed XML; :func:`binary_path` says where this platform's library must be.
"""

from __future__ import annotations

import stat
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .archive_limits import DEFAULT_LIMITS, ExtractionLimits, check_limits
from .errors import FMUError

__all__ = [
    "MODEL_DESCRIPTION",
    "archive_names",
    "binary_path",
    "check_fmu_archive",
    "read_fmi_version",
]

MODEL_DESCRIPTION = "modelDescription.xml"


def _unsafe_member(info: zipfile.ZipInfo) -> str | None:
    """Why an archive member would be written outside the extraction folder, or None."""
    name = info.filename
    if "\\" in name:
        return "it contains a backslash (zip names use forward slashes)"
    if name.startswith("/"):
        return "it is an absolute path"
    if ":" in name:
        return "it names a drive or device (':')"
    if ".." in name.split("/"):
        return "it climbs out of the folder with '..'"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "it is a symbolic link"
    return None


def check_fmu_archive(path: str | Path, limits: ExtractionLimits = DEFAULT_LIMITS) -> None:
    """Refuse an FMU file that is not a safe zip archive with ``modelDescription.xml``.

    Reads only the archive's directory (nothing is extracted). Raises :class:`FMUError`
    naming the file and the problem: not a zip archive; a member whose name climbs out of
    the extraction folder (``..``), is absolute, names a drive, has backslashes or is a
    symbolic link; no ``modelDescription.xml`` at the root; over the extraction ``limits``
    (:class:`~nnpid_cosim.blocks.fmu.archive_limits.ExtractionLimits`: total size, ratio,
    size of the model description). A folder (an extracted FMU) only needs its
    ``modelDescription.xml``, at most ``limits.max_description_bytes`` long.
    """
    path = Path(path)
    if path.is_dir():
        description = path / MODEL_DESCRIPTION
        if not description.is_file():
            raise FMUError(
                f"FMUBlock: {path} is a folder without {MODEL_DESCRIPTION}; give an .fmu file "
                "or the folder of an extracted FMU"
            )
        if description.stat().st_size > limits.max_description_bytes:
            raise FMUError(
                f"FMUBlock: {path}: its {MODEL_DESCRIPTION} is "
                f"{description.stat().st_size / 1e6:.3g} MB, over the limit of "
                f"{limits.max_description_bytes / 1e6:.3g} MB (limits: ExtractionLimits; pass "
                "limits=ExtractionLimits(...) to raise them)"
            )
        return
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise FMUError(
            f"FMUBlock: {path.name} is not an FMU: it is not a zip archive ({exc}); an FMU is a "
            f"zip file with {MODEL_DESCRIPTION} at its root"
        ) from None
    for info in infos:
        reason = _unsafe_member(info)
        if reason:
            raise FMUError(
                f"FMUBlock: {path.name} is refused: its member {info.filename!r} would be "
                f"written outside the extraction folder ({reason}); nothing was extracted"
            )
    try:
        check_limits(f"FMUBlock: {path.name}", infos, limits, MODEL_DESCRIPTION)
    except ValueError as exc:
        raise FMUError(str(exc)) from None
    names = [i.filename for i in infos]
    if MODEL_DESCRIPTION not in names:
        shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
        raise FMUError(
            f"FMUBlock: {path.name} is not an FMU: the archive has no {MODEL_DESCRIPTION} at "
            f"its root (it holds: {shown or 'nothing'})"
        )


def archive_names(path: str | Path) -> list[str]:
    """The member names of an FMU archive, or the relative file names of an extracted FMU."""
    path = Path(path)
    if path.is_dir():
        return [p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()]
    with zipfile.ZipFile(path) as archive:
        return archive.namelist()


def read_fmi_version(path: str | Path) -> str:
    """The ``fmiVersion`` attribute of the model description (FMUError if malformed)."""
    path = Path(path)
    try:
        if path.is_dir():
            text = (path / MODEL_DESCRIPTION).read_bytes()
        else:
            with zipfile.ZipFile(path) as archive:
                text = archive.read(MODEL_DESCRIPTION)
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FMUError(
            f"FMUBlock: {path.name}: {MODEL_DESCRIPTION} is malformed XML: {exc}"
        ) from None
    if root.tag != "fmiModelDescription":
        raise FMUError(
            f"FMUBlock: {path.name}: {MODEL_DESCRIPTION} has the root element <{root.tag}>, "
            "expected <fmiModelDescription>"
        )
    version = root.get("fmiVersion")
    if version is None:
        raise FMUError(f"FMUBlock: {path.name}: {MODEL_DESCRIPTION} has no fmiVersion attribute")
    return version


def binary_path(fmi_major: int, model_identifier: str) -> str:
    """Where this platform's shared library of ``model_identifier`` sits in the archive.

    FMI 2.0 uses fmpy's platform name (``linux64``, ``win64``, ``darwin64``), FMI 3.0 the
    platform tuple (``x86_64-linux``, ...).
    """
    import fmpy

    folder = fmpy.platform if fmi_major == 2 else fmpy.platform_tuple
    return f"binaries/{folder}/{model_identifier}{fmpy.sharedLibraryExtension}"
