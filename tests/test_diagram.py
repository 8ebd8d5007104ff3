"""The co-simulation master: exactness against closed forms and python-control, sample
ticks, event timing, the refusals of Diagram.check, and run-time failures."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    Port,
    Recorder,
    Step,
    Sum,
    UnitDelay,
)
from nnpid_cosim.diagram import (
    Diagram,
    DiagramError,
    NonFiniteSignalError,
    SimulationError,
)

# --------------------------------------------------------------------------- helpers


class PID(Block):
    """Discrete parallel PID: u = kp e + ki Ts sum_(j<=k) e_j + kd (e_k - e_(k-1)) / Ts."""

    direct_feedthrough = True

    def __init__(self, kp: float, ki: float, kd: float, Ts: float) -> None:
        self.kp, self.ki, self.kd, self.Ts = kp, ki, kd, Ts
        self.sample_period = Ts
        self.input_ports = {"e": Port(1, "rad")}
        self.output_ports = {"u": Port(1, "V")}

    def initialize(self, t0):
        self.integral = 0.0
        self.e_prev = 0.0

    def outputs(self, t, inputs):
        e = inputs["e"][0]
        integral = self.integral + self.Ts * e
        return {
            "u": np.array(
                [self.kp * e + self.ki * integral + self.kd * (e - self.e_prev) / self.Ts]
            )
        }

    def step(self, t, h, inputs):
        assert h == self.Ts
        e = inputs["e"][0]
        self.integral += self.Ts * e
        self.e_prev = e


def pid_statespace(kp, ki, kd, Ts):
    """The same PID as a discrete python-control system, states [integral, e_prev]."""
    return control.ss(
        [[1.0, 0.0], [0.0, 0.0]],
        [[Ts], [1.0]],
        [[ki, -kd / Ts]],
        [[kp + ki * Ts + kd / Ts]],
        Ts,
        inputs="e",
        outputs="u",
        name="pid",
    )


class Clock(Block):
    """Outputs the sample time t."""

    def __init__(self):
        self.input_ports = {}
        self.output_ports = {"t": Port(1, "s")}

    def outputs(self, t, inputs):
        return {"t": np.array([t])}


class Spy(Block):
    """Counts its calls; a sampled, non-feedthrough block whose output is its step count."""

    def __init__(self, sample_period=None, feedthrough=False):
        self.sample_period = sample_period
        self.direct_feedthrough = feedthrough
        self.input_ports = {"u": Port(1)}
        self.output_ports = {"n": Port(1)}
        self.calls = []
        self.terminated = 0

    def initialize(self, t0):
        self.n = 0
        self.calls = []

    def outputs(self, t, inputs):
        self.calls.append(("outputs", t, None if inputs is None else float(inputs["u"][0])))
        return {"n": np.array([float(self.n)])}

    def step(self, t, h, inputs):
        self.calls.append(("step", t, h))
        self.n += 1

    def terminate(self):
        self.terminated += 1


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


def first_order_loop(h, kp, K, tau, r, x0=0.0):
    """ref -> sum -> gain -> plant K/(tau s + 1), unity feedback."""
    d = Diagram(step=h)
    d.add("ref", Constant(r))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(kp))
    d.add("plant", LinearPlant(control.ss(-1 / tau, K / tau, 1.0, 0.0), x0=[x0]))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "plant.u")
    return d


# --------------------------------------------------------------------------- exactness


def test_time_is_t0_plus_k_h_never_accumulated():
    d = Diagram(step=1e-3, t0=0.1)
    d.add("c", Clock())
    r = d.run(10.1)
    k = np.arange(10001)
    np.testing.assert_array_equal(r.time, 0.1 + k * 1e-3)
    np.testing.assert_array_equal(r["c.t"], 0.1 + k * 1e-3)
    # an accumulated clock would have drifted by many ulps
    assert r.time[-1] == 0.1 + 10000 * 1e-3


def test_discrete_lti_loop_equals_the_closed_form_solution():
    h, kp, K, tau, r, x0 = 1e-3, 4.0, 2.0, 0.05, 0.7, 0.3
    res = first_order_loop(h, kp, K, tau, r, x0).run(0.5)
    a = math.exp(-h / tau)
    b = K * (1 - a)
    c = a - b * kp  # closed-loop pole
    x_ss = b * kp * r / (1 - c)
    k = np.arange(len(res.time))
    expected = c**k * x0 + (1 - c**k) * x_ss
    np.testing.assert_allclose(res["plant.y"], expected, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(res["kp.y"], kp * (r - expected), rtol=1e-12, atol=1e-13)


def test_discrete_statespace_loop_equals_the_matrix_closed_form():
    h = 2e-3
    A = np.array([[1.0, h], [-0.4, 0.9]])
    B = np.array([[0.0], [h]])
    C = np.array([[1.0, 0.0]])
    x0 = np.array([0.2, -0.1])
    kp, r = 3.0, 1.0
    d = Diagram(step=h)
    d.add("ref", Constant(r))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(kp))
    d.add("plant", LinearPlant(control.ss(A, B, C, 0.0, h), x0=x0))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "plant.u")
    res = d.run(0.4)
    Acl = A - kp * B @ C
    I2 = np.eye(2)
    expected = []
    for k in range(len(res.time)):
        P = np.linalg.matrix_power(Acl, k)
        x = P @ x0 + np.linalg.solve(I2 - Acl, (I2 - P) @ (B[:, 0] * kp * r))
        expected.append(x)
    np.testing.assert_allclose(res["plant.x"], np.array(expected), rtol=1e-11, atol=1e-13)


def _pid_loop_master(h, Ts, kp, ki, kd, plant, t_step, t_end):
    d = Diagram(step=h)
    d.add("ref", Step(time=t_step, final=1.0, unit="rad"))
    d.add("err", Sum("+-"))
    d.add("pid", PID(kp, ki, kd, Ts))
    d.add("plant", LinearPlant(plant, input_unit="V", output_unit="rad"))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "pid.e")
    d.connect("pid.u", "plant.u")
    return d.run(t_end)


def _pid_loop_interconnect(Ts, kp, ki, kd, plant, n_step, n):
    plant_d = control.c2d(control.ss(plant), Ts, "zoh")
    plant_d = control.ss(plant_d, inputs="u", outputs="y", name="plant")
    err = control.summing_junction(inputs=["r", "-y"], output="e", dt=Ts, name="err")
    loop = control.interconnect(
        [plant_d, pid_statespace(kp, ki, kd, Ts), err], inputs="r", outputs=["y", "u"]
    )
    T = np.arange(n) * Ts
    U = (np.arange(n) >= n_step).astype(float)
    resp = control.forced_response(loop, T, U)
    return resp.outputs


@pytest.mark.parametrize("every", [1, 5])
def test_sampled_pid_around_a_python_control_plant_equals_control_interconnect(every):
    h = 1e-3
    Ts = every * h
    kp, ki, kd = 8.0, 20.0, 0.05
    plant = control.tf([50.0], [0.05, 1.0, 0.0])  # DC-motor position, rad per V
    t_end, t_step = 0.6, 0.1
    res = _pid_loop_master(h, Ts, kp, ki, kd, plant, t_step, t_end)
    n = round(t_end / Ts) + 1
    ref = _pid_loop_interconnect(Ts, kp, ki, kd, plant, round(t_step / Ts), n)
    y_master = res["plant.y"][::every]
    u_master = res["pid.u"][::every]
    assert len(y_master) == n
    assert np.max(np.abs(ref[0])) > 0.5  # the loop does move
    np.testing.assert_allclose(y_master, ref[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(u_master, ref[1], rtol=1e-9, atol=1e-10)
    if every > 1:  # the PID output is held between its ticks
        u = res["pid.u"]
        for j in range(every):
            np.testing.assert_array_equal(u[j::every][: len(u_master) - 1], u_master[:-1])


def test_feedthrough_chain_sees_same_time_values_gauss_seidel():
    d = Diagram(step=1e-2)
    # added in reverse order: the schedule must still put the clock first
    d.add("g2", Gain(3.0, input_unit="s"))
    d.add("g1", Gain(2.0, input_unit="s"))
    d.add("clock", Clock())
    d.connect("clock.t", "g1.u")
    d.connect("g1.y", "g2.u")
    assert d.order() == ["clock", "g1", "g2"]
    r = d.run(1.0)
    np.testing.assert_allclose(r["g2.y"], 6.0 * r.time, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- sample ticks


def test_a_block_with_period_5h_is_called_only_on_its_ticks():
    h = 1e-3
    spy = Spy(sample_period=5 * h)
    d = Diagram(step=h)
    d.add("clock", Clock())
    d.add("spy", spy)
    d.connect("clock.t", "spy.u")
    r = d.run(0.1)
    steps = [c for c in spy.calls if c[0] == "step"]
    outs = [c for c in spy.calls if c[0] == "outputs"]
    tick_times = [k * h for k in range(0, 101, 5)]
    assert [c[1] for c in outs] == pytest.approx(tick_times, abs=1e-15)
    assert [c[1] for c in steps] == pytest.approx(tick_times[:-1], abs=1e-15)
    assert all(c[2] == 5 * h for c in steps)  # step(t, T, inputs)
    assert all(c[2] is None for c in outs)  # no feedthrough: outputs(t, None)
    n = r["spy.n"]
    np.testing.assert_array_equal(n, np.arange(101) // 5)  # held between ticks


def test_a_sampled_feedthrough_block_is_a_sample_and_hold():
    h = 1e-3
    g = Gain(1.0, input_unit="s")
    g.sample_period = 4 * h
    d = Diagram(step=h)
    d.add("clock", Clock())
    d.add("zoh", g)
    d.connect("clock.t", "zoh.u")
    r = d.run(0.02)
    k = np.arange(21)
    np.testing.assert_array_equal(r["zoh.y"], (k // 4 * 4) * h)


# --------------------------------------------------------------------------- events


@settings(max_examples=25, deadline=None, derandomize=True)
@given(n=st.integers(min_value=1, max_value=1500))
def test_a_step_at_half_a_second_is_applied_at_exactly_that_sample(n):
    h = 0.5 / n
    K, tau = 2.0, 0.1
    d = Diagram(step=h)
    d.add("ref", Step(time=0.5, initial=0.0, final=1.0))
    d.add("plant", LinearPlant(control.ss(-1 / tau, K / tau, 1.0, 0.0)))
    d.connect("ref.y", "plant.u")
    r = d.run(0.5 + 3 * h)
    y = r["ref.y"]
    np.testing.assert_array_equal(y, (np.arange(n + 4) >= n).astype(float))  # no slewing
    p = r["plant.y"]
    assert np.all(p[: n + 1] == 0.0)  # the plant sees the step over [0.5, 0.5 + h]
    assert p[n + 1] == pytest.approx(K * (1 - math.exp(-h / tau)), rel=1e-12)


# --------------------------------------------------------------------------- refusals


def _problem(d: Diagram, t_end: float = 0.1) -> str:
    with pytest.raises(DiagramError) as info:
        d.run(t_end)
    return str(info.value)


def test_refuses_an_unknown_block():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("nope.y", "g.u")
    assert _problem(d) == "connection 'nope.y -> g.u': no block named 'nope' (blocks: src, g)"


def test_refuses_unknown_ports_listing_the_ports():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("src.z", "g.u")
    assert "block 'src' (Constant) has no output port 'z' (output ports: y)" in _problem(d)
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("src.y", "g.x")
    msg = _problem(d)
    assert "block 'g' (Gain) has no input port 'x' (input ports: u)" in msg
    assert "block 'g' (Gain): input port 'u' is not connected" in msg


def test_refuses_an_unconnected_input():
    d = Diagram()
    d.add("src", Constant(1.0))
    d.add("sum", Sum("+-"))
    d.connect("src.y", "sum.u1")
    assert _problem(d) == "block 'sum' (Sum): input port 'u2' is not connected"


def test_refuses_an_input_driven_twice():
    d = Diagram()
    d.add("a", Constant(1.0))
    d.add("b", Constant(2.0))
    d.add("g", Gain(2.0))
    d.connect("a.y", "g.u")
    d.connect("b.y", "g.u")
    assert _problem(d) == "input 'g.u' is driven twice: by 'a.y' and by 'b.y'"


def test_refuses_mismatched_widths():
    d = Diagram()
    d.add("c", Constant([1.0, 2.0]))
    d.add("g", Gain(2.0, width=1))
    d.connect("c.y", "g.u")
    assert _problem(d) == (
        "connection 'c.y -> g.u': width mismatch, output 'c.y' has width 2 but input 'g.u' "
        "has width 1"
    )


def test_refuses_a_sample_period_that_is_not_a_multiple_of_the_step():
    d = Diagram(step=1e-3)
    d.add("clock", Clock())
    d.add("spy", Spy(sample_period=1.5e-3))
    d.connect("clock.t", "spy.u")
    assert _problem(d) == (
        "block 'spy' (Spy): sample_period 0.0015 s is not an integer multiple of the step "
        "0.001 s (nearest: 0.001 s or 0.002 s)"
    )
    d = Diagram(step=1e-3)
    d.add("spy", Spy(sample_period=-1.0))
    d.add("clock", Clock())
    d.connect("clock.t", "spy.u")
    assert "sample_period must be a number > 0 (s) or None, got -1.0" in _problem(d)


def test_refuses_an_end_time_that_is_not_a_multiple_of_the_step():
    d = Diagram(step=1e-3)
    d.add("clock", Clock())
    assert _problem(d, 1.0005) == (
        "t_end = 1.0005 s is not t0 + a whole number of steps of 0.001 s (nearest: 1 s or 1.001 s)"
    )
    assert "must be at least one step" in _problem(d, 0.0)


def test_refuses_an_algebraic_loop_naming_its_blocks():
    d = Diagram()
    d.add("ref", Constant(1.0))
    d.add("err", Sum("+-"))
    d.add("kp", Gain(2.0))
    d.add("ki", Gain(0.5))
    d.connect("ref.y", "err.u1")
    d.connect("err.y", "kp.u")
    d.connect("kp.y", "ki.u")
    d.connect("ki.y", "err.u2")
    msg = _problem(d)
    assert msg.startswith("algebraic loop through blocks 'err' -> 'kp' -> 'ki' -> 'err'")
    # the same loop broken by a block without direct feedthrough runs
    d2 = Diagram()
    d2.add("ref", Constant(1.0))
    d2.add("err", Sum("+-"))
    d2.add("kp", Gain(0.5))
    d2.add("z", UnitDelay(0.0))
    d2.connect("ref.y", "err.u1")
    d2.connect("err.y", "kp.u")
    d2.connect("kp.y", "z.u")
    d2.connect("z.y", "err.u2")
    y = d2.run(0.003)["z.y"]
    np.testing.assert_allclose(y, [0.0, 0.5, 0.25, 0.375])


def test_lists_every_problem_at_once():
    d = Diagram()
    d.add("s", Sum("++"))
    d.add("g", Gain(1.0))
    d.connect("x.y", "g.u")
    with pytest.raises(DiagramError) as info:
        d.run(0.1)
    assert len(info.value.problems) == 3
    assert str(info.value).startswith("the diagram has 3 problems:\n  - ")


def test_refuses_nonsense_when_building():
    d = Diagram()
    with pytest.raises(ValueError, match="no dots"):
        d.add("a.b", Constant(1.0))
    c = d.add("a", Constant(1.0))
    with pytest.raises(ValueError, match="already has a block named 'a'"):
        d.add("a", Constant(1.0))
    with pytest.raises(ValueError, match="already in the diagram as 'a'"):
        d.add("b", c)
    with pytest.raises(TypeError, match="must be an instance of nnpid_cosim.blocks.Block"):
        d.add("c", object())
    with pytest.raises(ValueError, match="'block.port'"):
        d.connect("a", "b.u")
    with pytest.raises(ValueError, match="step must be a finite number > 0"):
        Diagram(step=0.0)
    with pytest.raises(DiagramError, match="no blocks"):
        Diagram().run(1.0)
    with pytest.raises(
        DiagramError, match="record: no output port or logged signal 'a.z'; output ports: a.y"
    ):
        d.run(0.01, record=["a.z"])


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
    assert header == "time,ref.y,plant.y,plant.x,err.y,kp.y"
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


class _StateAndPassThrough(Block):
    """y = x (a unit-delay state), z = u (direct feedthrough): only z depends on u."""

    direct_feedthrough = True
    feedthrough_outputs = frozenset({"z"})

    def __init__(self) -> None:
        self.input_ports = {"u": Port()}
        self.output_ports = {"y": Port(), "z": Port()}
        self.x = 0.0

    def initialize(self, t0: float) -> None:
        self.x = 0.0

    def outputs(self, t, inputs):
        z = np.nan if inputs is None else float(inputs["u"][0])
        return {"y": np.array([self.x]), "z": np.array([z])}

    def step(self, t, h, inputs) -> None:
        self.x = float(inputs["u"][0])


def test_feedthrough_counts_only_the_wired_feedthrough_outputs():
    # a loop closed through y (not feedthrough) runs: y is the previous sample's u
    d = Diagram()
    d.add("ref", Constant(1.0))
    d.add("err", Sum("+-"))
    d.add("blk", _StateAndPassThrough())
    d.connect("ref.y", "err.u1")
    d.connect("blk.y", "err.u2")
    d.connect("err.y", "blk.u")
    assert d.order().index("blk") < d.order().index("err")
    r = d.run(0.004)
    # e_k = 1 - e_{k-1}: 1, 0, 1, 0, 1
    np.testing.assert_array_equal(r["err.y"], [1.0, 0.0, 1.0, 0.0, 1.0])
    # the same loop closed through z (feedthrough) is an algebraic loop
    d2 = Diagram()
    d2.add("ref", Constant(1.0))
    d2.add("err", Sum("+-"))
    d2.add("blk", _StateAndPassThrough())
    d2.connect("ref.y", "err.u1")
    d2.connect("blk.z", "err.u2")
    d2.connect("err.y", "blk.u")
    assert _problem(d2).startswith("algebraic loop through blocks 'err' -> 'blk' -> 'err'")
    # without a loop the declared feedthrough holds: a recorded z is the same sample's u
    d4 = Diagram()
    d4.add("ref", Constant(3.0))
    d4.add("blk", _StateAndPassThrough())
    d4.connect("ref.y", "blk.u")
    np.testing.assert_array_equal(d4.run(0.002)["blk.z"], [3.0, 3.0, 3.0])
    # wired downstream only, z sees the input of the same sample
    d3 = Diagram()
    d3.add("ref", Constant(2.0))
    d3.add("blk", _StateAndPassThrough())
    d3.add("g", Gain(1.0))
    d3.connect("ref.y", "blk.u")
    d3.connect("blk.z", "g.u")
    np.testing.assert_array_equal(d3.run(0.002)["g.y"], [2.0, 2.0, 2.0])
