"""The numpy law steps the package no longer holds are refused with where they went: each
removed name raises an error naming its oracle in tests/reference (which defines it), and
``backend="numpy"`` is refused with the backends that remain."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from nnpid_cosim.controllers import PID, PIDActor, make_controller
from nnpid_cosim.controllers.removed import REMOVED, RemovedNameError

TESTS = Path(__file__).resolve().parent


@pytest.mark.parametrize(("owner", "name"), sorted(REMOVED))
def test_a_removed_name_says_where_its_computation_went(owner, name):
    where = REMOVED[(owner, name)]
    defined = {n.name for n in ast.walk(ast.parse((TESTS / where).read_text()))
               if isinstance(n, ast.FunctionDef)}  # fmt: skip
    assert name in defined, f"tests/{where} has no {name}"
    if owner.startswith("nnpid_cosim."):
        module = importlib.import_module(owner)
        with pytest.raises(RemovedNameError, match=f"tests/{where}"):
            getattr(module, name)
        with pytest.raises(ImportError, match=f"{name} was removed"):
            exec(f"from {owner} import {name}", {})
    else:
        with pytest.raises(AttributeError, match=f"{owner}.{name} was removed.*tests/{where}"):
            getattr(PIDActor(), name)
    assert not hasattr(PIDActor(), "no_such_method")  # other names: a plain AttributeError


def test_the_numpy_backend_is_refused_with_the_backends_that_remain():
    message = r"backend 'numpy' was removed.*accepted: 'compiled', 'casadi'"
    with pytest.raises(ValueError, match=message):
        PID(backend="numpy")
    with pytest.raises(ValueError, match=message):
        make_controller("nnpid-ac", backend="numpy")
