"""Extraction limits and a checked extraction for the zip archives the project reads (FMU, SSP).

A zip archive can claim a small size and unpack to a huge one (a "zip bomb": 400 MB of
zeros fit in 440 KB), or carry a description file so large that parsing it takes minutes
and gigabytes. :class:`ExtractionLimits` states what an archive may hold before anything is
read or written; :func:`check_limits` checks an archive's directory against them (the sizes
in the directory are the sizes :mod:`zipfile` will write: it stops a member at its declared
size), and :func:`extract_checked` writes members only to paths that, resolved, lie inside
the target folder.

The defaults (total uncompressed 1 GiB, ratio 200:1 for any member over 1 MiB and for the
archive, a description file of at most 50 MB) are overridable per call
(``FMUBlock(..., limits=ExtractionLimits(max_total_bytes=4 * 2**30))``,
``from_ssp(..., limits=...)``).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import zipfile
from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "DEFAULT_LIMITS",
    "ExtractionLimits",
    "check_limits",
    "extract_checked",
    "inside",
    "path_inside",
]

#: members smaller than this are not held to the ratio (a small XML compresses 300:1 too)
_RATIO_FLOOR_BYTES = 2**20


@dataclasses.dataclass(frozen=True)
class ExtractionLimits:
    """What an archive may unpack to.

    Parameters
    ----------
    max_total_bytes : int
        Sum of the uncompressed member sizes (bytes); default 1 GiB.
    max_ratio : float
        Uncompressed / compressed size, for the whole archive and for every member over
        1 MiB (dimensionless); default 200.
    max_description_bytes : int
        Uncompressed size of ``modelDescription.xml`` or ``SystemStructure.ssd`` (bytes);
        default 50 MB.
    """

    max_total_bytes: int = 2**30
    max_ratio: float = 200.0
    max_description_bytes: int = 50 * 10**6

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(
                    f"ExtractionLimits.{field.name} must be a number > 0, got {value!r}"
                )


DEFAULT_LIMITS = ExtractionLimits()


def _mb(n: float) -> str:
    """A size in bytes for a message: ``"3.146 MB"``, ``"0.3 kB"``."""
    return f"{n / 1e3:.3g} kB" if n < 1e6 else f"{n / 1e6:.4g} MB"


def check_limits(
    label: str,
    infos: Iterable[zipfile.ZipInfo],
    limits: ExtractionLimits = DEFAULT_LIMITS,
    description: str | None = None,
) -> None:
    """Refuse an archive whose directory exceeds ``limits`` (ValueError naming the number).

    Parameters
    ----------
    label : str
        How the archive is named in the message (``"FMUBlock: x.fmu"``).
    infos : iterable of zipfile.ZipInfo
        The archive's directory.
    limits : ExtractionLimits
        The limits.
    description : str, optional
        The member held to ``max_description_bytes``.
    """
    infos = list(infos)
    how = "(limits: ExtractionLimits; pass limits=ExtractionLimits(...) to raise them)"
    total = sum(i.file_size for i in infos)
    packed = sum(i.compress_size for i in infos)
    if total > limits.max_total_bytes:
        raise ValueError(
            f"{label} is refused: it unpacks to {_mb(total)}, over the limit of "
            f"{_mb(limits.max_total_bytes)} {how}; nothing was extracted"
        )
    for info in infos:
        if description is not None and info.filename == description:
            if info.file_size > limits.max_description_bytes:
                raise ValueError(
                    f"{label} is refused: its {description} is {_mb(info.file_size)}, over "
                    f"the limit of {_mb(limits.max_description_bytes)} {how}"
                )
        if info.file_size > _RATIO_FLOOR_BYTES:
            ratio = info.file_size / max(info.compress_size, 1)
            if ratio > limits.max_ratio:
                raise ValueError(
                    f"{label} is refused: its member {info.filename!r} unpacks "
                    f"{_mb(info.compress_size)} into {_mb(info.file_size)} (ratio {ratio:.0f}:1,"
                    f" over the limit of {limits.max_ratio:g}:1) {how}; nothing was extracted"
                )
    if total > _RATIO_FLOOR_BYTES and total / max(packed, 1) > limits.max_ratio:
        raise ValueError(
            f"{label} is refused: it unpacks {_mb(packed)} into {_mb(total)} (ratio "
            f"{total / max(packed, 1):.0f}:1, over the limit of {limits.max_ratio:g}:1) {how}"
        )


def inside(folder: Path, name: str) -> bool:
    """Whether ``folder / name``, resolved (symbolic links followed, ``..`` removed), lies
    inside ``folder`` (resolved)."""
    root = Path(folder).resolve()
    target = (root / name).resolve()
    return target != root and root in target.parents


def path_inside(folder: Path, name: str, what: str) -> Path:
    """``folder / name`` if it lies inside ``folder`` (see :func:`inside`), else ValueError
    naming ``what`` and the path."""
    if not inside(folder, name):
        raise ValueError(
            f"{what}: {name!r} would be written outside its folder {folder} (to "
            f"{(Path(folder) / name).resolve()}); nothing was written there"
        )
    return Path(folder).resolve() / name


def extract_checked(
    archive: str | os.PathLike[str],
    folder: str | os.PathLike[str],
    label: str,
    limits: ExtractionLimits = DEFAULT_LIMITS,
    description: str | None = None,
) -> Path:
    """Extract ``archive`` into ``folder`` (created): limits first, then every member to a
    path checked with :func:`path_inside`; return the folder.

    Raises ValueError naming the member (outside the folder) or the limit (too large).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(archive) as zf:
        infos = zf.infolist()
        check_limits(label, infos, limits, description)
        targets = [(i, path_inside(folder, i.filename, f"{label}: member")) for i in infos]
        for info, target in targets:
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, target.open("wb") as dst:
                shutil.copyfileobj(src, dst)
    return folder
