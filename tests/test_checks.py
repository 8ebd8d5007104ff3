"""``check_choice`` and ``check_range`` (:mod:`nnpid_cosim.errors`): the refusal names the
value and what is accepted, in the project's words."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from nnpid_cosim.commands import UsageError
from nnpid_cosim.errors import check_choice, check_range
from nnpid_cosim.experiments.scenarios import run_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_a_choice_is_returned_or_refused_listing_the_accepted_ones():
    assert check_choice("plant", "fmu", ("analytical", "fmu")) == "fmu"
    with pytest.raises(ValueError) as info:
        check_choice("plant", "lego", ("analytical", "fmu"))
    assert str(info.value) == "unknown plant 'lego'; accepted: analytical, fmu"
    with pytest.raises(UsageError, match=r"^unknown mode 3; accepted: none$"):
        check_choice("mode", 3, [], error=UsageError)


@pytest.mark.parametrize(
    ("low", "high", "value", "message"),
    [
        (1, None, 0, "n must be >= 1, got 0"),
        (None, 5.0, 6.5, "n must be <= 5, got 6.5"),
        (0, 1, 2, "n must be in [0, 1], got 2"),
        (0, 1, math.nan, "n must be in [0, 1], got nan"),
        (None, None, math.nan, "n must be a number, got nan"),
    ],
)
def test_a_value_outside_its_range_is_refused_naming_the_range(low, high, value, message):
    with pytest.raises(ValueError) as info:
        check_range("n", value, low, high)
    assert str(info.value) == message


def test_a_value_inside_its_range_is_returned():
    assert check_range("n", 1, 1, 1) == 1 and check_range("n", -1e300) == -1e300


def test_run_scenario_refuses_an_unknown_plant_through_check_choice():
    with pytest.raises(ValueError) as info:
        run_scenario("no-load", "pid", plant="lego")
    assert str(info.value) == "unknown plant 'lego'; accepted: analytical, fmu"


def _hand_built_accepted_messages(root: Path) -> dict[str, list[int]]:
    """path -> lines of string literals (docstrings excepted) that write "accepted:"."""
    found: dict[str, list[int]] = {}
    for folder in ("nnpid_cosim", "plants", "analysis", "fmus"):
        for path in sorted((root / folder).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel == "nnpid_cosim/errors.py" or "build" in path.relative_to(root).parts:
                continue
            tree = ast.parse(path.read_text(), rel)
            docstrings = {
                id(node.body[0].value)
                for node in ast.walk(tree)
                if isinstance(node, DOCUMENTED)
                and node.body
                and isinstance(node.body[0], ast.Expr)
                and isinstance(node.body[0].value, ast.Constant)
            }
            lines = [
                node.lineno
                for node in ast.walk(tree)
                if isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and "accepted:" in node.value
                and id(node) not in docstrings
            ]
            if lines:
                found[rel] = sorted(lines)
    return found


DOCUMENTED = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)


def test_no_module_builds_an_accepted_message_by_hand():
    """Every "...; accepted: ..." refusal comes from nnpid_cosim/errors.py, so the words
    are the same everywhere; a new hand-built one fails here with its file and line."""
    assert _hand_built_accepted_messages(ROOT) == {}


def test_the_scan_finds_a_hand_built_message(tmp_path):
    module = tmp_path / "nnpid_cosim" / "new.py"
    module.parent.mkdir()
    module.write_text(
        '"""Docstring: ``unknown x; accepted: a`` is an example, not a message."""\n\n\n'
        "def f(x):\n"
        '    """Also a docstring: accepted: a."""\n'
        "    raise ValueError(f\"unknown x {x!r}; accepted: \" + 'a, b')\n"
    )
    assert _hand_built_accepted_messages(tmp_path) == {"nnpid_cosim/new.py": [6]}
