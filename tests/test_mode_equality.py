"""The run modes agree to the last bit on every registered controller and scenario.

(Every registered controller has a law, NMPC's SQP included: ``auto`` runs each accelerated,
without a note.)

``mode="auto"`` (the default of ``run_scenario``, ``simulate``, ``sweep``, ``tune`` and
``reproduce``) runs the analytical closed loops accelerated, so the published numbers rest
on the accelerated mode giving what the Python master gives. Every pair (controller,
scenario or task) is run in both modes over a short horizon that passes the first samples,
the controllers' first learning steps and their sampled ticks; the longer runs, the faults,
the events and the failures are compared in tests/test_accelerated.py and
tests/test_run_modes.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Gain, Port, Step
from nnpid_cosim.controllers import CONTROLLERS, has_control_law
from nnpid_cosim.diagram import AccelerationError, Diagram, NotAcceleratedWarning
from nnpid_cosim.experiments.scenarios import SCENARIOS, run_scenario
from nnpid_cosim.experiments.tasks import TASKS

T_END = 0.25  # s: 250 samples, 25 ticks of a 10 ms controller

PAIRS = [(s, c) for s in (*SCENARIOS, *TASKS) for c in CONTROLLERS]


@pytest.mark.parametrize(("scenario", "controller"), PAIRS)
def test_both_modes_and_auto_give_the_same_run_bit_for_bit(scenario, controller):
    normal = run_scenario(scenario, controller, t_end=T_END, mode="normal")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        auto = run_scenario(scenario, controller, t_end=T_END)
    notes = [str(w.message) for w in caught if issubclass(w.category, NotAcceleratedWarning)]
    assert has_control_law(controller)
    assert notes == [] and auto.signals.mode == "accelerated"  # accelerated, without a note
    assert normal.signals.mode == "normal"
    assert normal.signals.signals == auto.signals.signals
    for name in normal.signals.signals:
        np.testing.assert_array_equal(normal.signals[name], auto.signals[name], err_msg=name)
    assert (normal.diverged, normal.failed) == (auto.diverged, auto.failed)
    # the controllers hold the same final state after both
    a, b = normal.controller_block.state, auto.controller_block.state
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)
    # the loop did move: the comparison is not between two resting arms
    assert np.ptp(normal.u) > 0


class _Doubler(Block):
    """A Python block without a symbolic form."""

    direct_feedthrough = True

    def __init__(self) -> None:
        self.input_ports = {"u": Port(1)}
        self.output_ports = {"y": Port(1)}

    def outputs(self, t, inputs):
        return {"y": 2.0 * inputs["u"]}


def _with_python_block() -> Diagram:
    d = Diagram(step=1e-3)
    d.add("src", Step(time=0.005, final=1.0))
    d.add("twice", _Doubler())
    d.add("gain", Gain(3.0))
    d.connect("src.y", "twice.u")
    d.connect("twice.y", "gain.u")
    return d


def test_auto_runs_a_diagram_with_a_python_block_in_normal_mode_with_one_note_naming_it():
    d = _with_python_block()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        auto = d.run(0.01)
    notes = [w for w in caught if issubclass(w.category, NotAcceleratedWarning)]
    assert len(notes) == 1
    assert str(notes[0].message) == (
        "mode='auto' runs this diagram in normal mode (the Python master): this block has "
        "no symbolic form: 'twice' (_Doubler)"
    )
    assert auto.mode == "normal"
    np.testing.assert_array_equal(auto["gain.y"], d.run(0.01, mode="normal")["gain.y"])
    assert auto["gain.y"][-1] == 6.0
    with pytest.raises(AccelerationError, match="'twice' \\(_Doubler\\)"):
        d.run(0.01, mode="accelerated")  # asked for by name: refused, never a fallback
