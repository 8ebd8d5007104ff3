"""A run's outcome: run-time failures (NaN signals, block exceptions, wrong outputs) with
the partial result, and the result object (access, CSV, recorded subsets, plot)."""

from __future__ import annotations

import numpy as np
import pytest
from diagram_helpers import Spy, first_order_loop

from nnpid_cosim.blocks import (
    Block,
    Gain,
    Port,
    Recorder,
)
from nnpid_cosim.diagram import (
    Diagram,
    NonFiniteSignalError,
    SimulationError,
)

# --------------------------------------------------------------------------- helpers


class Failing(Block):
    """Raises in the given phase at the given time."""

    def __init__(self, phase, at=0.0):
        self.phase, self.at = phase, at
        self.input_ports = {}
        self.output_ports = {"y": Port(1)}
        self.terminated = 0

    def initialize(self, t0):
        if self.phase == "initialize":
            raise RuntimeError("cannot start")

    def outputs(self, t, inputs):
        if self.phase == "outputs" and t >= self.at - 1e-12:
            raise ZeroDivisionError("oops")
        if self.phase == "nan" and t >= self.at - 1e-12:
            return {"y": np.array([np.nan])}
        return {"y": np.array([1.0])}

    def step(self, t, h, inputs):
        if self.phase == "step" and t >= self.at - 1e-12:
            raise ValueError("bad step")

    def terminate(self):
        self.terminated += 1


# --------------------------------------------------------------------------- failures


def test_nan_at_an_input_stops_the_run_with_block_port_time_and_partial_result():
    h = 1e-3
    spy = Spy()
    d = Diagram(step=h)
    d.add("src", Failing("nan", at=0.05))
    d.add("g", Gain(2.0))
    d.add("spy", spy)
    d.connect("src.y", "g.u")
    d.connect("g.y", "spy.u")
    with pytest.raises(NonFiniteSignalError) as info:
        d.run(0.1)
    err = info.value
    assert str(err).startswith(
        "non-finite value [nan] at input 'g.u' (Gain) at t = 0.05 s, coming from 'src.y'"
    )
    assert (err.block, err.port, err.source) == ("g", "u", "src.y")
    assert err.time == pytest.approx(0.05)
    res = err.result
    assert not res.complete and len(res.time) == 51  # samples 0 .. 0.05 s, the NaN included
    assert np.isnan(res["src.y"][-1]) and np.all(res["src.y"][:-1] == 1.0)
    # nothing was stepped with the NaN, and every block was terminated
    assert spy.n == 50 and spy.terminated == 1


def test_nan_on_an_unconsumed_signal_does_not_stop_the_run():
    d = Diagram(step=1e-3)
    d.add("src", Failing("nan", at=0.05))
    r = d.run(0.1)
    assert np.isnan(r["src.y"][-1])


def test_block_exceptions_are_wrapped_with_name_phase_and_time():
    for phase, fragment in [
        (
            "outputs",
            "failed in outputs() at t = 0.004 s: ZeroDivisionError: oops",
        ),
        ("step", "failed in step() at t = 0.004 s: ValueError: bad step"),
        ("initialize", "failed in initialize() at t = 0 s: RuntimeError: cannot start"),
    ]:
        bad = Failing(phase, at=0.004)
        spy = Spy()
        d = Diagram(step=1e-3)
        d.add("bad", bad)
        d.add("spy", spy)
        d.connect("bad.y", "spy.u")
        with pytest.raises(SimulationError) as info:
            d.run(0.01)
        assert str(info.value) == f"block 'bad' (Failing) {fragment}"
        assert info.value.block == "bad" and info.value.phase == phase
        assert info.value.__cause__ is not None
        assert bad.terminated == 1  # terminate is always called
        assert spy.terminated == (1 if phase != "initialize" else 0)
        if phase == "step":
            assert len(info.value.result.time) == 5


def test_outputs_of_the_wrong_width_or_ports_are_reported():
    class Wrong(Block):
        def __init__(self, out):
            self.input_ports, self.output_ports, self.out = {}, {"y": Port(2)}, out

        def outputs(self, t, inputs):
            return self.out

    d = Diagram()
    d.add("w", Wrong({"y": np.zeros(3)}))
    with pytest.raises(SimulationError, match=r"output port 'y' has width 2 but outputs\(\) "
                       r"returned shape \(3,\) at t = 0 s"):  # fmt: skip
        d.run(0.01)
    d = Diagram()
    d.add("w", Wrong({"z": np.zeros(2)}))
    with pytest.raises(SimulationError, match=r"returned ports \['z'\], expected \['y'\]"):
        d.run(0.01)


# --------------------------------------------------------------------------- result


def test_result_access_csv_record_subset_and_plot(tmp_path):
    d = first_order_loop(1e-3, 2.0, 1.0, 0.1, 1.0)
    d.add("rec", Recorder({"y": 1}))
    d.connect("plant.y", "rec.y")
    r = d.run(0.2)
    assert set(r.signals) == {"ref.y", "err.y", "kp.y", "plant.y", "plant.x"}
    assert r.units["plant.y"] == "1"
    np.testing.assert_array_equal(r["plant.x[1]"], r["plant.y"])
    np.testing.assert_array_equal(d.blocks["rec"]["y"], r["plant.y"])  # recorder saw t_end too
    path = r.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0]
    assert header == "time [s],ref.y [1],plant.y [1],plant.x [1],err.y [1],kp.y [1]"
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, 0], r.time)
    np.testing.assert_array_equal(table[:, 2], r["plant.y"])  # 17 digits: exact round trip
    sub = d.run(0.2, record=["plant.y"])
    assert sub.signals == ["plant.y"]
    np.testing.assert_array_equal(sub["plant.y"], r["plant.y"])
    with pytest.raises(KeyError, match="no recorded signal 'kp.y'; recorded: plant.y"):
        sub["kp.y"]

    import matplotlib

    matplotlib.use("Agg")
    fig = r.plot(["plant.y", "kp.y"])
    assert len(fig.axes) == 2
    assert fig.axes[0].get_ylabel() == "plant.y\n[1]"
