"""The co-simulation master's numbers: exactness against closed forms and python-control,
sample ticks, and event timing."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from diagram_helpers import Clock, Spy, first_order_loop
from hypothesis import given, settings
from hypothesis import strategies as st

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    Port,
    Step,
    Sum,
)
from nnpid_cosim.diagram import (
    Diagram,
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
