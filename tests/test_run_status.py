"""One status of a run (:class:`~nnpid_cosim.run_status.RunStatus`) in every result and
record, the old spellings read, and :class:`ScenarioRun` as a view over its result."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Gain, Port
from nnpid_cosim.diagram import Diagram, NonFiniteSignalError, SimulationError
from nnpid_cosim.diagram.result import SimulationResult, sidecar_path
from nnpid_cosim.experiments.scenarios import run_scenario
from nnpid_cosim.experiments.sweep import make_config
from nnpid_cosim.experiments.sweep.worker import RunResult
from nnpid_cosim.run_status import RunStatus


class _Source(Block):
    """Outputs 1, then ``bad`` (NaN, or a raise) from ``at`` seconds on."""

    def __init__(self, at: float, bad: str) -> None:
        self.at, self.bad = at, bad
        self.input_ports = {}
        self.output_ports = {"y": Port(1)}

    def outputs(self, t, inputs):
        if t >= self.at - 1e-12:
            if self.bad == "raise":
                raise RuntimeError("the sensor fell off")
            return {"y": np.array([np.nan])}
        return {"y": np.array([1.0])}


def _partial(bad: str) -> SimulationResult:
    d = Diagram(step=1e-3)
    d.add("src", _Source(0.005, bad))
    d.add("g", Gain(2.0))
    d.connect("src.y", "g.u")
    with pytest.raises(SimulationError) as info:
        d.run(0.01)
    assert isinstance(info.value, NonFiniteSignalError) == (bad == "nan")
    assert info.value.result is not None
    return info.value.result


def test_the_status_is_its_value_as_text_and_as_a_key():
    assert [m.value for m in RunStatus] == ["ok", "diverged", "failed"]
    assert RunStatus.DIVERGED == "diverged" and str(RunStatus.FAILED) == "failed"
    assert f"{RunStatus.OK}" == "ok" and json.dumps([RunStatus.OK]) == '["ok"]'
    counts = Counter([RunStatus.OK, RunStatus.OK, RunStatus.FAILED])
    assert (counts["ok"], counts["failed"], counts["diverged"]) == (2, 1, 0)
    assert not RunStatus.OK.stopped_early and RunStatus.DIVERGED.stopped_early


@pytest.mark.parametrize("value", ["complete", "OK", " ok", "", None, True, 0])
def test_a_value_that_is_no_status_is_refused_naming_the_accepted_ones(value):
    with pytest.raises(ValueError) as info:
        RunStatus.read(value)
    assert str(info.value) == f"not a run status: {value!r}; accepted: ok, diverged, failed"


@pytest.mark.parametrize(
    ("record", "status"),
    [
        ({"status": "diverged"}, RunStatus.DIVERGED),
        ({"complete": True}, RunStatus.OK),  # a result sidecar before RunStatus
        ({"complete": False}, RunStatus.FAILED),
        ({"diverged": True, "failed": False}, RunStatus.DIVERGED),  # run.json before
        ({"diverged": False, "failed": True}, RunStatus.FAILED),
        ({"diverged": False, "failed": False}, RunStatus.OK),
        ({}, RunStatus.OK),
    ],
)
def test_old_records_are_read_in_the_one_spelling(record, status):
    assert RunStatus.from_record(record) is status


def test_a_partial_result_says_whether_it_diverged_or_failed():
    nan, raised = _partial("nan"), _partial("raise")
    assert nan.status is RunStatus.DIVERGED and not nan.complete
    assert raised.status is RunStatus.FAILED and not raised.complete
    assert len(nan.time) == 6  # samples 0 .. 5 ms, the NaN included
    assert nan.renamed({"g.y": "out"}).status is RunStatus.DIVERGED


def test_the_sidecar_holds_the_status_and_an_old_one_is_still_read(tmp_path):
    path = _partial("nan").to_csv(tmp_path / "run.csv")
    meta = json.loads(sidecar_path(path).read_text())
    assert meta["status"] == "diverged" and "complete" not in meta
    assert SimulationResult.from_csv(path).status is RunStatus.DIVERGED
    del meta["status"]
    sidecar_path(path).write_text(json.dumps({**meta, "complete": False}))
    assert SimulationResult.from_csv(path).status is RunStatus.FAILED
    sidecar_path(path).write_text(json.dumps({**meta, "complete": True}))
    assert SimulationResult.from_csv(path).status is RunStatus.OK


def test_a_run_result_holds_a_run_status_whatever_it_was_given():
    config = make_config("no-load", "pid", 100, t_end=0.01)
    given = RunResult(config, "diverged")
    assert given.status is RunStatus.DIVERGED and given.diverged and not given.failed
    assert RunResult(config, RunStatus.FAILED).failed
    with pytest.raises(ValueError, match="not a run status: 'complete'"):
        RunResult(config, "complete")


def test_a_scenario_run_is_a_view_over_its_result():
    run = run_scenario("no-load", "pid", t_end=0.02, mode="normal")
    result = run.signals
    assert run.status is RunStatus.OK and not run.diverged and not run.failed
    assert run.time is result.time
    for name, signal in [("r", "reference.y"), ("q", "plant.q"), ("y", "plant.q"),
                         ("u", "controller.u"), ("tau_d", "disturbance.y")]:  # fmt: skip
        array = getattr(run, name)
        assert array.shape == (21, 4) and np.shares_memory(array, result[signal]), name
        assert getattr(run, name) is array  # computed once
    assert run.u_applied is None  # no stuck actuator, no sensor block (y is q) on no-load
    # the same memory: a change of the result shows in the run's arrays
    result["plant.q"][3, 2] = 123.0
    assert run.q[3, 2] == 123.0
