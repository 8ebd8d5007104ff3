"""The accelerated run mode (``Diagram.run(..., mode="accelerated")``) against the Python master.

Every comparison runs the same diagram in both modes and asks for agreement to 1e-9 in the
joint angles (rad) over 5 s; the fused loop calls the same generated C of the arm's step and
of the controllers' laws, so the runs below agree to the last bit where the loop is the same
arithmetic, and the tolerance only covers BLAS summation order (the LTI plant's matrix
products). No timing here: see benchmarks/bench_master.py.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    MeasurementNoise,
    Port,
    Pulse,
    Saturation,
    SensorDropout,
    Step,
    StuckActuator,
    Sum,
    TorquePulse,
    UnitDelay,
)
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.blocks.controller import Controller
from nnpid_cosim.blocks.references import QuinticReference
from nnpid_cosim.controllers import PID
from nnpid_cosim.diagram import (
    AccelerationError,
    Diagram,
    DivergenceError,
    NonFiniteSignalError,
    SimulationError,
    Subsystem,
)
from nnpid_cosim.experiments.scenarios import build_diagram, weight_check
from nnpid_cosim.plants import Q0_HANGING, Q_REF

H = 1e-3
TOL = 1e-9  # rad


def _arm_loop(
    controller: Block, *, disturbance: Block | None = None, watch: bool = True
) -> Diagram:
    d = Diagram(step=H)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", controller, watch=watch)  # watch=False: not even the default weight watch
    d.add("arm", ArmPlantBlock())
    d.add("tau", disturbance if disturbance is not None else Constant(np.zeros(4), unit="N m"))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


def _same(a, b, tol: float = TOL) -> None:
    """Same signals, columns, units and times; values within ``tol``."""
    assert a.signals == b.signals
    assert a.units == b.units
    np.testing.assert_array_equal(a.time, b.time)
    assert a.complete and b.complete
    for s in a.signals:
        assert a[s].shape == b[s].shape, s
        assert np.max(np.abs(a[s] - b[s]), initial=0.0) <= tol, s


def test_pid_and_arm_agree_with_the_python_master_over_5_s():
    d = _arm_loop(PID(), disturbance=TorquePulse())
    normal = d.run(5.0)
    fast = d.run(5.0, mode="accelerated")
    _same(normal, fast)
    # the loop did move the arm: the comparison is not between two resting arms
    assert np.max(np.abs(normal["arm.q"][-1] - Q0_HANGING)) > 0.5


def _nnpid_ac_loop(check=None) -> Diagram:
    """NNPID-AC (registered settings, seed 100) around the arm, watched by ``check``."""
    d = _arm_loop(Controller("nnpid-ac", seed=100))
    d.watch("ctl", check or weight_check())
    return d


def test_nnpid_ac_and_arm_agree_with_logged_gains_and_leave_the_same_weights():
    d = _nnpid_ac_loop()
    ctl = d.blocks["ctl"]
    record = ["arm.q", "arm.qd", "ctl.u", "ctl.kp", "ctl.ki", "ctl.kd"]
    normal = d.run(5.0, record=record)
    w_normal = np.array(ctl.state["w"])
    fast = d.run(5.0, record=record, mode="accelerated")
    _same(normal, fast)
    # the weights learned (they moved from the seed's) and the block holds the final ones
    assert np.max(np.abs(w_normal - ctl.initial_state()["w"])) > 1e-3
    np.testing.assert_allclose(np.array(ctl.state["w"]), w_normal, rtol=0, atol=1e-9)
    assert np.ptp(fast["ctl.kp"][:, 0]) > 0  # the logged gains do change


def _linear_loop(
    pid_period: float | None = None, ref: Block | None = None, faults: bool = False
) -> Diagram:
    """A joint as an LTI plant under a delayed P control with a pulse train added and the
    command saturated (the delay sampled every ``pid_period`` s); with ``faults`` the
    command sticks at -1 V from 2 to 2.5 s and the measurement drops out from 1 to 1.3 s."""
    joint = control.tf([0.5269], [0.001573, 1.0, 0.0])
    d = Diagram(step=H)
    d.add("ref", ref if ref is not None else Step(time=0.25, final=0.5, unit="rad"))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(20.0, input_unit="rad", output_unit="V"))
    d.add("sat", Saturation(-5.0, 5.0))
    d.add("joint", LinearPlant(joint, input_unit="V", output_unit="rad"))
    d.add("delay", UnitDelay(0.0, sample_period=pid_period))
    d.add("pulse", Pulse(0.3, start=1.0, duration=0.2, period=1.5, unit="V"))
    d.add("mix", Sum("++"))
    d.connect("ref.y", "err.u1")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "delay.u")
    d.connect("delay.y", "mix.u1")
    d.connect("pulse.y", "mix.u2")
    d.connect("mix.y", "sat.u")
    if faults:
        d.add("stuck", StuckActuator(2.0, 0.5, value=-1.0, unit="V"))
        d.add("dropout", SensorDropout(1.0, 0.3, unit="rad"))
        d.connect("sat.y", "stuck.u")
        d.connect("stuck.y", "joint.u")
        d.connect("joint.y", "dropout.u")
        d.connect("dropout.y", "err.u2")
    else:
        d.connect("sat.y", "joint.u")
        d.connect("joint.y", "err.u2")
    return d


def test_a_linear_loop_agrees_with_the_python_master():
    d = _linear_loop()
    _same(d.run(5.0), d.run(5.0, mode="accelerated"))


def test_a_block_sampled_at_5_steps_is_held_between_its_ticks_as_in_the_python_master():
    d = _linear_loop(pid_period=5 * H)
    normal, fast = d.run(5.0), d.run(5.0, mode="accelerated")
    _same(normal, fast)
    y = fast["delay.y"].reshape(-1)
    # held over each period of 5 samples, and it does change from one tick to the next
    periods = y[:-1].reshape(-1, 5)
    assert np.all(periods == periods[:, :1])
    assert np.count_nonzero(np.diff(periods[:, 0])) > 100


def test_a_controller_with_a_10_ms_period_agrees():
    d = _arm_loop(PID(ts=0.01, kp=12.0, ki=0.5, kd=-0.2))
    _same(d.run(5.0), d.run(5.0, mode="accelerated"))


def test_subsystems_noise_and_a_tabulated_reference_agree():
    inner = Diagram()
    inner.add("noise", MeasurementNoise(np.radians(0.05), seed=7, width=4, unit="rad"))
    inner.add("g", Gain(1.0))
    inner.connect("noise.y", "g.u")
    sensor = Subsystem(inner, inputs={"u": "noise.u"}, outputs={"y": "g.y"})
    d = Diagram(step=H)
    d.add("ref", QuinticReference(Q0_HANGING, Q_REF, start=0.1, duration=1.0, unit="rad"))
    d.add("ctl", PID())
    d.add("arm", ArmPlantBlock())
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("sensor", sensor)
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "sensor.u")
    d.connect("sensor.y", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    normal = d.run(2.0, record=["arm.q", "sensor.g.y", "ctl.u", "arm.tau_m"])
    fast = d.run(2.0, record=["arm.q", "sensor.g.y", "ctl.u", "arm.tau_m"], mode="accelerated")
    _same(normal, fast)
    assert np.std(fast["sensor.g.y"] - fast["arm.q"]) > 1e-4  # the noise is there


def test_faults_agree_a_stuck_actuator_and_a_sensor_dropout():
    d = _linear_loop(faults=True)
    normal, fast = d.run(5.0), d.run(5.0, mode="accelerated")
    _same(normal, fast)
    t = fast.time
    held = (t >= 1.0 - 1e-9) & (t < 1.3 - 1e-9)
    assert np.ptp(fast["dropout.y"][held]) == 0 and np.ptp(fast["joint.y"][held]) > 0
    stuck = (t >= 2.0 - 1e-9) & (t < 2.5 - 1e-9)
    assert np.all(fast["stuck.y"][stuck] == -1.0)


def test_the_payload_change_task_runs_accelerated_as_built_by_the_scenarios():
    d = build_diagram("payload-change", "pid")
    normal = d.run(5.0)
    fast = d.run(5.0, mode="accelerated")
    _same(normal, fast)
    assert fast["payload.y"][-1] == 2.0 and fast["payload.y"][0] == 0.0


class _Opaque(Block):
    """A pass-through without a symbolic form."""

    direct_feedthrough = True

    def __init__(self) -> None:
        self.input_ports = {"u": Port(4, "V")}
        self.output_ports = {"y": Port(4, "V")}

    def outputs(self, t, inputs):
        return {"y": inputs["u"]}


def test_a_block_without_a_symbolic_form_is_refused_naming_it_and_nothing_runs():
    d = Diagram(step=H)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", PID())
    d.add("opaque", _Opaque())
    arm = d.add("arm", ArmPlantBlock())
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "opaque.u")
    d.connect("opaque.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    arm.set_state(np.full(12, 0.25))
    with pytest.raises(AccelerationError) as info:
        d.run(1.0, mode="accelerated")
    message = str(info.value)
    assert "'opaque' (_Opaque)" in message
    assert "Accepted: Constant" in message and "ArmPlantBlock" in message
    assert "mode='normal'" in message
    np.testing.assert_array_equal(arm.state, np.full(12, 0.25))  # not even initialised
    d.run(0.01)  # the normal mode runs it


class _Integrator(Block):
    """x_(k+1) = x_k + h u_k, y = x: a block of one's own with a symbolic form."""

    log_ports = {"twice": Port(1, "rad")}

    def __init__(self) -> None:
        self.input_ports = {"u": Port(1, "rad")}
        self.output_ports = {"y": Port(1, "rad")}
        self.x = np.zeros(1)

    def initialize(self, t0):
        self.x = np.zeros(1)

    def outputs(self, t, inputs):
        return {"y": self.x}

    def step(self, t, h, inputs):
        self.x = self.x + h * inputs["u"]

    def log(self, t):
        return {"twice": 2.0 * self.x}

    def symbolic_step(self, h):
        from nnpid_cosim.diagram.symbolic import SymbolicStep

        def set_state(x):
            self.x = np.array(x)

        return SymbolicStep(
            ("Integrator",), self.x.copy(), np.array([h]),
            outputs=lambda t, x, p, ins, tab: {"y": x},
            update=lambda t, x, p, ins, tab: (x + p[0] * ins["u"], None),
            set_state=set_state,
        )  # fmt: skip


def test_a_block_of_ones_own_runs_through_its_symbolic_step_and_keeps_its_final_state():
    d = Diagram(step=H)
    d.add("src", Step(time=0.1, final=2.0, unit="rad"))
    block = d.add("int", _Integrator())
    d.connect("src.y", "int.u")
    normal = d.run(1.0)
    x_normal = block.x.copy()
    fast = d.run(1.0, mode="accelerated")
    _same(normal, fast, tol=1e-12)
    np.testing.assert_allclose(block.x, x_normal, rtol=0, atol=1e-12)
    assert fast["int.y"][-1] == pytest.approx(2.0 * 0.9, abs=1e-9)
    # its logged signal has no symbolic form: asking for it is refused, nothing runs
    with pytest.raises(AccelerationError, match="logged signal 'int.twice' of _Integrator has no"):
        d.run(1.0, record=["int.y", "int.twice"], mode="accelerated")


def test_an_unknown_mode_is_refused():
    with pytest.raises(
        ValueError, match="^unknown run mode 'fast'; accepted: auto, normal, accelerated$"
    ):
        _linear_loop().run(1.0, mode="fast")


class _Bomb(Block):
    """A reference that is NaN from ``at`` (s) on: a source without a step (tabulated)."""

    def __init__(self, at: float) -> None:
        self.at = at
        self.output_ports = {"y": Port(1, "rad")}

    def outputs(self, t, inputs):
        return {"y": np.array([np.nan if t >= self.at - 1e-12 else 0.5])}


def _nan_loop() -> Diagram:
    return _linear_loop(ref=_Bomb(0.5))


@pytest.mark.parametrize("mode", ["normal", "accelerated"])
def test_a_nan_stops_the_run_at_the_sample_it_is_consumed(mode):
    with pytest.raises(NonFiniteSignalError) as info:
        _nan_loop().run(1.0, mode=mode)
    err = info.value
    assert (err.block, err.port, err.source) == ("err", "u1", "ref.y")
    assert err.time == pytest.approx(0.5)
    assert "non-finite value [nan] at input 'err.u1' (Sum) at t = 0.5" in str(err)
    assert err.result is not None and not err.result.complete
    assert len(err.result) == 501  # samples 0..500, the last one with the NaN
    assert np.all(np.isfinite(err.result["joint.y"]))


def test_a_nan_gives_the_same_message_and_partial_result_in_both_modes():
    errors = {}
    for mode in ("normal", "accelerated"):
        with pytest.raises(NonFiniteSignalError) as info:
            _nan_loop().run(1.0, mode=mode)
        errors[mode] = info.value
    assert str(errors["normal"]) == str(errors["accelerated"])
    _same_partial(errors["normal"].result, errors["accelerated"].result)


def _same_partial(a, b):
    assert len(a) == len(b) and a.signals == b.signals
    for s in a.signals:
        np.testing.assert_array_equal(np.isnan(a[s]), np.isnan(b[s]))
        np.testing.assert_allclose(a[s], b[s], rtol=0, atol=TOL)


def test_the_newton_check_of_the_arm_is_kept():
    # an arm stepped with 50 ms steps and one Newton iteration does not converge
    def loop():
        d = Diagram(step=0.05)
        d.add("ref", Constant(Q_REF, unit="rad"))
        d.add("ctl", PID(ts=0.05))
        d.add("arm", ArmPlantBlock(newton_iterations=1))
        d.add("tau", Constant(np.zeros(4), unit="N m"))
        d.connect("ref.y", "ctl.r")
        d.connect("arm.q", "ctl.y")
        d.connect("ctl.u", "arm.u")
        d.connect("tau.y", "arm.tau_d")
        return d

    errors = {}
    for mode in ("normal", "accelerated"):
        with pytest.raises(SimulationError) as info:
            loop().run(1.0, mode=mode)
        errors[mode] = info.value
    assert "NewtonConvergenceError" in str(errors["normal"])
    assert str(errors["normal"]) == str(errors["accelerated"])
    assert len(errors["normal"].result) == len(errors["accelerated"].result)


@pytest.mark.parametrize("kind", ["weight_check", "a check of ones own"])
def test_a_watch_stops_the_accelerated_run_at_the_same_step_with_the_same_message(kind):
    w0 = Controller("nnpid-ac", seed=100).initial_state()["w"]
    measure = {
        "weight_check": lambda w: float(np.max(np.abs(w))),
        "a check of ones own": lambda w: float(np.max(np.abs(w - w0))),
    }[kind]
    seen: list[float] = []

    d = _arm_loop(Controller("nnpid-ac", seed=100))
    d.watch("ctl", lambda block: seen.append(measure(np.asarray(block.state["w"]))))
    d.run(1.0)
    # a limit between the largest value of the first 20 steps and the next larger one
    largest = max(seen[:20])
    first = next(j for j, m in enumerate(seen) if m > largest)
    limit = (largest + seen[first]) / 2

    def own(block):
        value = measure(np.asarray(block.state["w"]))
        return f"the weights moved by {value:.9g}" if value > limit else None

    check = weight_check(limit) if kind == "weight_check" else own
    errors = {}
    for mode in ("normal", "accelerated"):
        with pytest.raises(DivergenceError) as info:
            _nnpid_ac_loop(check).run(5.0, mode=mode)
        errors[mode] = info.value
    assert str(errors["normal"]) == str(errors["accelerated"])
    assert errors["accelerated"].time == pytest.approx((first + 1) * H)
    _same_partial(errors["normal"].result, errors["accelerated"].result)


def test_a_non_symmetric_matrix_gain_gives_the_same_output_in_both_modes_bit_for_bit():
    k = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    # inputs whose products and sums are exact in binary, so that the result does not depend
    # on the order of summation (numpy's BLAS and the generated C differ in it by an ulp)
    u = np.array([0.5, -1.25, 2.0])
    d = Diagram(step=H)
    d.add("u", Constant(u))
    d.add("g", Gain(k))
    d.connect("u.y", "g.u")
    normal, fast = d.run(0.01, mode="normal"), d.run(0.01, mode="accelerated")
    np.testing.assert_array_equal(fast["g.y"], normal["g.y"])
    # and both are K u = (4, 7.75): K read row by row into a column-major matrix would give
    # [[1, 3, 5], [2, 4, 6]] u = (6.75, 8)
    np.testing.assert_array_equal(fast["g.y"], np.tile([4.0, 7.75], (11, 1)))


def test_a_watch_on_a_structure_first_run_unwatched_still_stops_the_accelerated_run():
    # a record list of this test's own, so that the loop is first compiled here, unwatched
    # (without the learner's default weight watch too: the same structure, no watch)
    record = ["arm.q", "ctl.kd"]
    unwatched = _arm_loop(Controller("nnpid-ac", seed=100), watch=False)
    unwatched.run(0.2, record=record, mode="accelerated")
    seen: list[float] = []
    probe = _arm_loop(Controller("nnpid-ac", seed=100))
    probe.watch("ctl", lambda block: seen.append(float(np.max(np.abs(block.state["w"])))))
    probe.run(0.2, mode="normal")
    # a limit that the learner passes after a few samples: the weight check fires there
    first = next(j for j, m in enumerate(seen) if m > max(seen[:20]))
    limit = (max(seen[:20]) + seen[first]) / 2
    errors = {}
    for mode in ("normal", "accelerated"):
        with pytest.raises(DivergenceError) as info:
            _nnpid_ac_loop(weight_check(limit)).run(0.2, record=record, mode=mode)
        errors[mode] = info.value
    assert errors["accelerated"].time == errors["normal"].time == pytest.approx((first + 1) * H)
    assert str(errors["normal"]) == str(errors["accelerated"])
