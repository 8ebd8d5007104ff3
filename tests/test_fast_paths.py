"""The shortcuts of the run loop and the plant keep every number and every report as before.

Constants are read once per run and held; the arm steps in place with its outputs as views
of its state; the plant checks its inputs with one dot product; the weight watch is bounded
by one sum of squares. Each test compares against the long way, computed independently.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.experiments.scenarios import weight_check
from nnpid_cosim.plants import Q0_HANGING, ArmPlant, NonFiniteInputError

H = 1e-3


def test_a_constant_is_read_once_per_run_and_held_in_every_row():
    c = Constant([1.5, -2.0], unit="rad")
    calls = []
    bound = c.outputs

    def counting(t, inputs):
        calls.append(t)
        return bound(t, inputs)

    c.outputs = counting  # an instance attribute: the class's outputs, so still held
    d = Diagram(step=H)
    d.add("c", c)
    result = d.run(10 * H, mode="normal")  # the Python master's fast path
    assert calls == [0.0]
    assert np.array_equal(result["c.y"], np.tile([1.5, -2.0], (11, 1)))
    d.run(5 * H, mode="normal")  # every run reads it again at t0
    assert calls == [0.0, 0.0]


class _Ramp(Constant):
    """A Constant whose outputs change with t: not held."""

    def outputs(self, t, inputs):
        return {"y": self.value * t}


def test_a_constant_subclass_that_overrides_outputs_is_called_every_step():
    assert Constant(1.0).constant_outputs is True
    assert _Ramp(2.0).constant_outputs is False
    d = Diagram(step=H)
    d.add("r", _Ramp(2.0))
    result = d.run(4 * H)
    assert np.allclose(result["r.y"], 2.0 * np.arange(5) * H, rtol=0, atol=1e-15)


def test_the_plant_step_in_place_equals_the_step_into_a_new_array():
    plant = ArmPlant(h=H)
    u, tau = np.array([2.0, -3.0, 1.0, 0.5]), np.array([0.1, 0.0, -0.2, 0.0])
    x_new = plant.initial_state(Q0_HANGING)
    x_in_place = x_new.copy()
    for _ in range(20):
        x_new = plant.step(x_new, u, tau)
        returned = plant.step(x_in_place, u, tau, out=x_in_place)
        assert returned is x_in_place
    assert np.array_equal(x_new, x_in_place)


def test_a_refused_plant_step_leaves_out_as_it_was():
    plant = ArmPlant(h=H)
    x = plant.initial_state(Q0_HANGING)
    before = x.copy()
    with pytest.raises(NonFiniteInputError, match="u"):
        plant.step(x, np.array([0.0, np.nan, 0.0, 0.0]), np.zeros(4), out=x)
    assert np.array_equal(x, before)


def test_a_copied_arm_block_has_outputs_of_its_own_state():
    block = ArmPlantBlock()
    twin = copy.deepcopy(block)
    moved = np.arange(12, dtype=float)
    twin.set_state(moved)
    assert np.array_equal(twin.outputs(0.0, None)["qd"], moved[4:8])
    assert np.array_equal(block.outputs(0.0, None)["q"], Q0_HANGING)


class _Weights:
    def __init__(self, w):
        self.state = {"w": np.asarray(w, dtype=float)}


@pytest.mark.parametrize(
    ("w", "diverged"),
    [
        (np.full((4, 6), 0.9e6), False),  # sum of squares above limit^2, every |w| below
        (np.full((4, 6), 1e6), False),  # at the limit
        ([[0.0, 1e6 * (1 + 1e-12)]], True),
        ([[0.0, -2e6]], True),
        ([[0.0, np.nan]], True),
        ([[np.inf, 0.0]], True),
        ([[1e200, 0.0]], True),  # its square overflows
    ],
)
def test_the_weight_watch_reports_exactly_the_weights_beyond_the_limit(w, diverged):
    message = weight_check(1e6)(_Weights(w))
    assert (message is not None) == diverged
    worst = np.where(np.isnan(w), np.inf, np.abs(w)).max()
    assert (worst > 1e6) == diverged


def test_the_weight_watch_with_an_unusual_limit_keeps_the_plain_comparison():
    assert weight_check(-1.0)(_Weights([[0.0]])) is not None  # no weight is <= -1
    assert weight_check(1e300)(_Weights([[1e299, 1e299]])) is None
    assert weight_check(1e300)(_Weights([[np.inf]])) is not None


def test_an_arm_block_whose_attributes_were_deep_copied_outputs_its_state():
    block = ArmPlantBlock()
    block.__dict__.update(copy.deepcopy(vars(block)))  # as the linearisation's snapshots do
    block.set_state(np.arange(12, dtype=float))
    assert np.array_equal(block.outputs(0.0, None)["i"], np.arange(8, 12, dtype=float))
