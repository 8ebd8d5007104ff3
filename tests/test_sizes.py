"""Small modules and functions: no module over 500 lines, no function over 80, docstrings
excluded (the style rule of docs/architecture.md section 2).

``LONG_FUNCTIONS`` lists the functions that were over the limit when the rule was made a
test, each to be split; the test fails on any other function or module over the limit, and
on a listed function that is now within it (so the list only shrinks).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("nnpid_cosim", "plants", "analysis", "fmus")
MODULE_LIMIT = 500
FUNCTION_LIMIT = 80

#: "path::function" -> its length (lines, docstrings excluded) when the rule became a test
LONG_FUNCTIONS: dict[str, int] = {
    "nnpid_cosim/blocks/fmu/block.py::__init__": 97,
    "nnpid_cosim/controllers/laws/learning_laws.py::nnpid_ac_spec": 88,
    "nnpid_cosim/diagram/compile.py::compile": 130,
    "nnpid_cosim/diagram/ssp.py::ssd_text": 104,
    "nnpid_cosim/experiments/report.py::write_outputs": 117,
    "nnpid_cosim/experiments/sweep/campaign.py::run_campaign": 132,
    "nnpid_cosim/experiments/sweep/summary.py::summary_markdown": 90,
    "nnpid_cosim/files/diagram_file.py::_build_into": 105,
    "fmus/cheader.py::c_header": 99,
    "fmus/controller.py::_rows": 94,
    "fmus/variables.py::_rows": 125,
}


def _docstring_lines(tree: ast.AST) -> set[int]:
    found: set[int] = set()
    for node in ast.walk(tree):
        kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
        if isinstance(node, kinds) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                if isinstance(first.value.value, str):
                    found.update(range(first.lineno, first.end_lineno + 1))
    return found


def _lengths() -> tuple[dict[str, int], dict[str, int]]:
    """(module path -> length, "path::function" -> length), docstrings excluded."""
    modules: dict[str, int] = {}
    functions: dict[str, int] = {}
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if "/build/" in rel:
                continue
            text = path.read_text()
            tree = ast.parse(text)
            docs = _docstring_lines(tree)
            n_lines = len(text.splitlines())
            modules[rel] = sum(1 for i in range(1, n_lines + 1) if i not in docs)
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    span = range(node.lineno, node.end_lineno + 1)
                    length = sum(1 for i in span if i not in docs)
                    key = f"{rel}::{node.name}"
                    functions[key] = max(length, functions.get(key, 0))
    return modules, functions


def test_no_module_is_over_the_limit() -> None:
    modules, _ = _lengths()
    assert {m: n for m, n in modules.items() if n > MODULE_LIMIT} == {}


def test_no_function_is_over_the_limit_beyond_the_listed_ones() -> None:
    _, functions = _lengths()
    long = {f for f, n in functions.items() if n > FUNCTION_LIMIT}
    assert sorted(long - set(LONG_FUNCTIONS)) == [], "split these functions"
    assert sorted(set(LONG_FUNCTIONS) - long) == [], "within the limit now: unlist them"


def test_the_count_excludes_docstrings_only() -> None:
    tree = ast.parse('def f():\n    """doc\n\n    more"""\n\n    # comment\n    return 1\n')
    assert _docstring_lines(tree) == {2, 3, 4}
