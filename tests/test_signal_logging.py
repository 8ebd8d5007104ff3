"""Signal logging: internal signals declared as optional ports, recorded only when asked,
without changing any other signal."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Constant, Port
from nnpid_cosim.diagram import Diagram, DiagramError, SimulationError


class Counter(Block):
    """A sampled block with a state n (its tick count) and a logged signal 2 n."""

    log_ports = {"twice": Port(1, "1", "twice the tick count")}

    def __init__(self, sample_period=None, fail_at=None) -> None:
        self.sample_period = sample_period
        self.output_ports = {"n": Port(1)}
        self.n = 0.0
        self.log_calls = 0
        self.fail_at = fail_at

    def initialize(self, t0):
        self.n = 0.0
        self.log_calls = 0

    def outputs(self, t, inputs):
        return {"n": np.array([self.n])}

    def log(self, t):
        self.log_calls += 1
        if self.fail_at is not None and t >= self.fail_at:
            raise RuntimeError("log failed")
        return {"twice": np.array([2.0 * self.n])}

    def step(self, t, h, inputs):
        self.n += 1.0


def test_a_logged_signal_is_recorded_only_when_asked_and_held_between_ticks():
    block = Counter(sample_period=3e-3)
    d = Diagram(step=1e-3)
    d.add("c", block)
    plain = d.run(0.01)
    assert plain.signals == ["c.n"] and block.log_calls == 0  # no cost when not asked
    logged = d.run(0.01, record=["c.n", "c.twice"])
    np.testing.assert_array_equal(logged["c.n"], plain["c.n"])
    np.testing.assert_array_equal(logged["c.twice"], 2.0 * plain["c.n"])
    assert block.log_calls == 4  # ticks at 0, 3, 6, 9 ms only
    assert logged.units["c.twice"] == "1" and logged.signals == ["c.n", "c.twice"]


def test_unknown_and_wired_logged_signals_are_refused_by_name():
    d = Diagram()
    d.add("c", Counter())
    with pytest.raises(DiagramError, match="record: no output port or logged signal 'c.thrice'; "
                       "output ports: c.n; logged signals: c.twice"):  # fmt: skip
        d.run(0.01, record=["c.thrice"])
    d.add("sink", Block())
    d.blocks["sink"].input_ports = {"u": Port(1)}
    d.connect("c.twice", "sink.u")
    with pytest.raises(DiagramError, match="'twice' is a logged signal: record it with "
                       r"record=\['c.twice'\], it cannot be wired"):  # fmt: skip
        d.check()


def test_a_failing_log_names_the_block_and_keeps_the_partial_result():
    d = Diagram()
    d.add("c", Counter(fail_at=0.005))
    with pytest.raises(SimulationError, match=r"block 'c' \(Counter\) failed in log\(\) at "
                       "t = 0.005 s: RuntimeError: log failed") as info:  # fmt: skip
        d.run(0.01, record=["c.twice"])
    np.testing.assert_array_equal(info.value.result["c.twice"], 2.0 * np.arange(5))


def test_the_arm_logs_its_motor_torques_which_hold_it_against_gravity():
    plants = pytest.importorskip("nnpid_cosim.plants")
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    params = plants.ArmParameters(payload=1.0)
    q0 = np.array([0.3, -0.8, 0.6, 0.2])
    u_hold = plants.ArmModel().holding_command(q0, params)
    d = Diagram(step=1e-3)
    d.add("u", Constant(u_hold, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", ArmPlantBlock(parameters=params, q0=q0))
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    plain = d.run(0.2)
    logged = d.run(0.2, record=["arm.q", "arm.i", "arm.tau_m"])
    np.testing.assert_array_equal(logged["arm.q"], plain["arm.q"])  # logging changes nothing
    assert logged.units["arm.tau_m"] == "N m"
    # at rest the motors carry the gravity load: N k i = G(q0), an independent expression
    gravity = np.asarray(plants.ArmModel().gravity_torque(q0, params.to_vector())).ravel()
    np.testing.assert_allclose(logged["arm.tau_m"][-1], gravity, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(logged["arm.q"][-1], q0, atol=1e-6)


def test_a_learning_controller_logs_its_gains_r_and_counters_without_changing_the_run():
    from nnpid_cosim.blocks import Controller

    d = Diagram(step=1e-3)
    d.add("ref", Constant([0.1, 0.2, 0.3, 0.4], unit="rad"))
    d.add("q", Constant(np.zeros(4), unit="rad"))
    d.add("ctl", Controller("nnpid-ac", seed=1))
    d.connect("ref.y", "ctl.r")
    d.connect("q.y", "ctl.y")
    plain = d.run(0.02)
    names = ["ctl.kp", "ctl.ki", "ctl.kd", "ctl.R", "ctl.guard_events", "ctl.downdate_failures"]
    logged = d.run(0.02, record=["ctl.u", *names])
    np.testing.assert_array_equal(logged["ctl.u"], plain["ctl.u"])
    assert [logged.units[n] for n in names] == ["V/rad", "V/(rad s)", "V s/rad", "V^2", "1", "1"]
    assert all(logged.width(n) == 4 for n in names)
    # the gains logged at the last stepped sample are those of the weights the run ended with
    ctl = d.blocks["ctl"]
    for j, n in enumerate(names[:3]):
        np.testing.assert_allclose(logged[n][-2], ctl.effective_gains[:, j], rtol=1e-12)
    np.testing.assert_array_equal(logged["ctl.guard_events"][-2], ctl.guard_events)
    assert np.all(np.isfinite(logged["ctl.R"])) and np.ptp(logged["ctl.kp"][:, 0]) > 0
