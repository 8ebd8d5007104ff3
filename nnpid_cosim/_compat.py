"""Old import paths of modules that moved, kept working with a deprecation warning.

The re-layout of 2026-12 moved the experiments (scenarios, tasks, ablations, the campaign
engine ``sweep``, ``tuning``, the report) into :mod:`nnpid_cosim.experiments` and the
diagram files (loading, saving, block registry, TOML helpers) into :mod:`nnpid_cosim.files`
(docs/architecture.md section 2). :data:`MOVED` maps each old name to its new one; the
finder that ``nnpid_cosim/__init__.py`` installs answers an import of an old name (or of a
submodule below it) with the new module itself, the same object, so classes, registries
and monkeypatching agree, and warns with a DeprecationWarning.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

__all__ = ["MOVED", "MovedModuleFinder", "install", "new_name"]

MOVED: dict[str, str] = {
    "nnpid_cosim.scenarios": "nnpid_cosim.experiments.scenarios",
    "nnpid_cosim.tasks": "nnpid_cosim.experiments.tasks",
    "nnpid_cosim.ablations": "nnpid_cosim.experiments.ablations",
    "nnpid_cosim.sweep": "nnpid_cosim.experiments.sweep",
    "nnpid_cosim.tuning": "nnpid_cosim.experiments.tuning",
    "nnpid_cosim.analysis.report": "nnpid_cosim.experiments.report",
    "nnpid_cosim.diagram_file": "nnpid_cosim.files.diagram_file",
    "nnpid_cosim.diagram_toml": "nnpid_cosim.files.diagram_toml",
    "nnpid_cosim.block_registry": "nnpid_cosim.files.block_registry",
    "nnpid_cosim.tomlfile": "nnpid_cosim.files.tomlfile",
    "nnpid_cosim.commands.run_record": "nnpid_cosim.experiments.run_record",
}


def new_name(name: str) -> str | None:
    """The new dotted name of ``name`` if it (or a package above it) moved, else None."""
    for old, new in MOVED.items():
        if name == old or name.startswith(old + "."):
            return new + name[len(old) :]
    return None


class _AliasLoader(importlib.abc.Loader):
    """Loads an old name as the module of its new name (no second copy)."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.target}; import it from there "
            "(the old path will be removed)",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the new module is already imported."""


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """A meta-path finder that answers the old names in :data:`MOVED`."""

    def find_spec(self, fullname, path=None, target=None):  # noqa: D401 - importlib protocol
        target_name = new_name(fullname)
        if target_name is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(target_name))


def install() -> None:
    """Put :class:`MovedModuleFinder` first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())
