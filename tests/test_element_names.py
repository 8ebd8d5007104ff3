"""The one parser of ``"name[i]"`` (:mod:`nnpid_cosim.element_names`) and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.diagram.result import SimulationResult
from nnpid_cosim.element_names import (
    element_base,
    element_offset,
    group_elements,
    split_element,
)


@pytest.mark.parametrize(
    ("name", "parts"),
    [
        ("q[2]", ("q", 2)),
        ("arm.q[12]", ("arm.q", 12)),
        ("u[0]", ("u", 0)),  # python-control's 0-based labels read as written
        ("a[1][2]", ("a[1]", 2)),  # the last index is the element
        ("q", ("q", None)),
        ("q[x]", ("q[x]", None)),  # not digits: a whole name
        ("[2]", ("[2]", None)),  # no base: a whole name
        ("q[2]x", ("q[2]x", None)),
        ("q[-1]", ("q[-1]", None)),
        ("q[ 2]", ("q[ 2]", None)),
    ],
)
def test_split_element(name, parts):
    assert split_element(name) == parts
    assert element_base(name) == parts[0]


def test_group_elements_keeps_the_order():
    names = ["u[1]", "t", "u[2]", "tau_d[1]", "x[y]"]
    assert group_elements(names) == {
        "u": ["u[1]", "u[2]"],
        "t": ["t"],
        "tau_d": ["tau_d[1]"],
        "x[y]": ["x[y]"],
    }


def test_element_offset_is_zero_based():
    assert [element_offset(f"q[{i}]", 4) for i in (1, 2, 3, 4)] == [0, 1, 2, 3]


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("q[0]", "'q[0]': q has elements 1..4 (1-based)"),
        ("q[5]", "'q[5]': q has elements 1..4 (1-based)"),
        ("q", "'q' names no element: write q[i] with i in 1..4"),
        ("q[x]", "'q[x]' names no element: write q[x][i] with i in 1..4"),
    ],
)
def test_element_offset_refuses_what_is_no_element_of_the_vector(name, message):
    with pytest.raises(KeyError) as info:
        element_offset(name, 4)
    assert info.value.args[0] == message


def test_a_result_reads_elements_through_the_parser():
    data = np.arange(12.0).reshape(3, 4)
    result = SimulationResult(
        np.arange(3.0), data, {"arm.q": (0, 3), "s": (3, 4)}, {"arm.q": "rad", "s": "1"},
        step=1.0,
    )  # fmt: skip
    assert np.array_equal(result["arm.q[2]"], data[:, 1])
    with pytest.raises(KeyError) as info:
        result["arm.q[4]"]
    assert info.value.args[0] == "'arm.q[4]': arm.q has elements 1..3 (1-based)"
    with pytest.raises(KeyError, match="no recorded signal 'v'"):
        result["v[1]"]
