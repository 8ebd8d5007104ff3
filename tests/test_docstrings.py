"""What the README says of the docstrings: every module of the package has one, and so has
every public function at module level (read with :mod:`ast`, so nothing is imported)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the repository folders of the installed package (pyproject's package-dir)
FOLDERS = ("nnpid_cosim", "plants", "analysis", "fmus")


def _modules() -> list[tuple[Path, ast.Module]]:
    found = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "build" not in path.relative_to(ROOT).parts:
                found.append((path, ast.parse(path.read_text(), str(path))))
    return found


def _undocumented(modules: list[tuple[Path, ast.Module]]) -> tuple[list[str], list[str]]:
    """The modules without a docstring, and the public module-level functions without one."""
    modules_without, functions_without = [], []
    for path, tree in modules:
        name = str(path.relative_to(ROOT))
        if not ast.get_docstring(tree):
            modules_without.append(name)
        for node in tree.body:
            if (
                isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                and not node.name.startswith("_")
                and not ast.get_docstring(node)
            ):
                functions_without.append(f"{name}:{node.lineno} {node.name}")
    return modules_without, functions_without


def test_every_module_and_public_function_has_a_docstring():
    modules = _modules()
    assert len(modules) > 150  # the four folders were found
    modules_without, functions_without = _undocumented(modules)
    assert not modules_without, f"modules without a docstring: {modules_without}"
    assert not functions_without, f"public functions without a docstring: {functions_without}"


def test_the_check_finds_a_missing_docstring(tmp_path):
    source = "def public(x):\n    return x\n\ndef _private():\n    pass\n"
    tree = ast.parse(source)
    path = ROOT / "nnpid_cosim" / "planted.py"
    assert _undocumented([(path, tree)]) == (
        ["nnpid_cosim/planted.py"],
        ["nnpid_cosim/planted.py:1 public"],
    )
