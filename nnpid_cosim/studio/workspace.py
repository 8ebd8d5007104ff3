"""The studio's workspace: the one folder whose files the studio may read and write.

Every path the page sends is relative to the workspace root; it is resolved (symbolic
links followed) and refused with :class:`WorkspaceError` when the result lies outside the
root, so that ``../../etc/passwd``, an absolute path elsewhere or a link pointing out of the
folder cannot be read or written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["OutsideWorkspaceError", "Workspace", "WorkspaceError"]

#: file suffixes the listing shows, by kind
_KINDS = {".toml": "diagram", ".fmu": "fmu", ".ssp": "ssp", ".svg": "picture"}
#: folders never listed (virtual environments, caches, version control, node packages)
_SKIPPED = {".git", ".venv", "venv", "node_modules", "__pycache__", ".pytest_cache"}


class WorkspaceError(NnpidCosimError, ValueError):
    """A path the page sent names no usable file of the workspace."""


class OutsideWorkspaceError(WorkspaceError):
    """A path the page sent resolves outside the workspace."""


@dataclass(frozen=True)
class Workspace:
    """The folder ``root`` (resolved at creation) that bounds every read and write.

    Parameters
    ----------
    root : Path
        The workspace folder; it must exist.
    """

    root: Path

    def __post_init__(self) -> None:
        root = Path(self.root).expanduser().resolve()
        if not root.is_dir():
            raise WorkspaceError(f"workspace {self.root} is not a folder")
        object.__setattr__(self, "root", root)

    def resolve(self, relative: object, *, must_exist: bool = True, suffix: str = "") -> Path:
        """The absolute path of ``relative`` inside the workspace.

        Parameters
        ----------
        relative : str
            A path relative to the workspace root (as the page lists it).
        must_exist : bool
            Refuse a path that names no existing file or folder.
        suffix : str
            Required suffix (``".toml"``), or ``""`` for any.

        Raises
        ------
        WorkspaceError
            ``relative`` is not a non-empty string, resolves outside the root, lacks
            ``suffix``, or (``must_exist``) does not exist.
        """
        if not isinstance(relative, str) or not relative.strip() or "\0" in relative:
            raise WorkspaceError(f"path must be a non-empty string, got {relative!r}")
        path = (self.root / relative).resolve()
        if path != self.root and self.root not in path.parents:
            raise OutsideWorkspaceError(
                f"path {relative!r} is outside the workspace {self.root}; the studio reads and "
                "writes only inside it (start it with --workspace DIR for another folder)"
            )
        if suffix and path.suffix.lower() != suffix:
            raise WorkspaceError(f"path {relative!r} must end in {suffix}")
        if must_exist and not path.exists():
            raise WorkspaceError(f"path {relative!r} does not exist in the workspace")
        return path

    def relative(self, path: Path) -> str:
        """``path`` (inside the workspace) as the page names it: relative, with ``/``."""
        return Path(path).resolve().relative_to(self.root).as_posix()

    def listing(self, max_files: int = 2000) -> list[dict[str, str]]:
        """The diagram files, FMUs, SSP archives and pictures of the workspace, and the
        ``reproduce`` output folders (those holding a ``table1.md`` or ``report.md``), as
        ``{"path", "kind"}`` sorted by path; at most ``max_files`` entries."""
        found: list[dict[str, str]] = []
        stack = [self.root]
        while stack and len(found) < max_files:
            folder = stack.pop()
            try:
                entries = sorted(folder.iterdir())
            except OSError:
                continue
            names = {e.name for e in entries}
            if folder != self.root and names & {"report.md", "table1.md"}:
                found.append({"path": _posix(folder, self.root), "kind": "results"})
            for entry in entries:
                if entry.name in _SKIPPED or entry.name.startswith("."):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    stack.append(entry)
                elif entry.suffix.lower() in _KINDS:
                    found.append(
                        {"path": _posix(entry, self.root), "kind": _KINDS[entry.suffix.lower()]}
                    )
        return sorted(found, key=lambda f: f["path"])[:max_files]


def _posix(path: Path, root: Path) -> str:
    """``path`` (found by walking ``root``) relative to ``root``, with ``/``."""
    return path.relative_to(root).as_posix()
