"""``check_choice`` and ``check_range`` (:mod:`nnpid_cosim.errors`): the refusal names the
value and what is accepted, in the project's words."""

from __future__ import annotations

import math

import pytest

from nnpid_cosim.commands import UsageError
from nnpid_cosim.errors import check_choice, check_range
from nnpid_cosim.experiments.scenarios import run_scenario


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
