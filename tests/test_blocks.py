"""The block library, block by block, against hand-computed values."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

from nnpid_cosim.blocks import (
    Constant,
    Drive,
    Gain,
    LinearPlant,
    MeasurementNoise,
    Pulse,
    Recorder,
    Saturation,
    Step,
    Sum,
    TorquePulse,
    UnitDelay,
)
from nnpid_cosim.diagram import Diagram


def sample(block, t):
    return block.outputs(t, None)["y"]


# --------------------------------------------------------------------------- sources


def test_constant_and_step():
    c = Constant([1.0, 2.0], unit="rad")
    assert c.output_ports["y"].width == 2 and c.output_ports["y"].unit == "rad"
    np.testing.assert_array_equal(sample(c, 3.0), [1.0, 2.0])
    s = Step(time=0.5, initial=[0.0, 1.0], final=2.0)
    np.testing.assert_array_equal(sample(s, 0.499), [0.0, 1.0])
    np.testing.assert_array_equal(sample(s, 500 * 1e-3), [2.0, 2.0])
    # one rounding error below the step time still counts as the step sample
    np.testing.assert_array_equal(sample(s, math.nextafter(0.5, 0.0)), [2.0, 2.0])
    with pytest.raises(ValueError, match="different lengths"):
        Step(initial=[0, 0], final=[1, 1, 1])


def test_torque_pulse_is_the_papers_disturbance_exactly_50_samples_long():
    d = Diagram(step=1e-3)
    d.add("dist", TorquePulse())
    r = d.run(3.0)
    y = r["dist.y"]
    assert y.shape == (3001, 4) and r.units["dist.y"] == "N m"
    on = np.flatnonzero(y[:, 0] != 0.0)
    np.testing.assert_array_equal(on, np.arange(2000, 2050))  # [2.0, 2.05) at 1 kHz
    assert np.all(y[on] == -10.0)


def test_pulse_train():
    p = Pulse(amplitude=3.0, start=0.1, duration=0.02, period=0.05, baseline=-1.0)
    t = np.arange(0, 301) * 1e-3
    y = np.array([sample(p, tk)[0] for tk in t])
    k = np.arange(301)
    expected = np.where((k >= 100) & ((k - 100) % 50 < 20), 3.0, -1.0)
    np.testing.assert_array_equal(y, expected)
    with pytest.raises(ValueError, match="period must be None or > duration"):
        Pulse(duration=0.1, period=0.05)


# --------------------------------------------------------------------------- signal


def test_gain_scalar_vector_and_matrix():
    np.testing.assert_array_equal(Gain(2.0, width=3).outputs(0, {"u": np.ones(3)})["y"], 2.0)
    np.testing.assert_array_equal(Gain([1.0, -2.0]).outputs(0, {"u": np.ones(2)})["y"], [1, -2])
    g = Gain([[1.0, 2.0, 3.0], [0.0, 1.0, 0.0]], input_unit="rad", output_unit="V")
    assert g.input_ports["u"].width == 3 and g.output_ports["y"].width == 2
    assert g.output_ports["y"].unit == "V"
    np.testing.assert_array_equal(g.outputs(0, {"u": np.array([1.0, 1.0, 2.0])})["y"], [9, 1])


def test_sum_and_saturation():
    s = Sum("+-+", width=2)
    assert list(s.input_ports) == ["u1", "u2", "u3"]
    y = s.outputs(0, {"u1": np.array([1.0, 2.0]), "u2": np.array([3.0, 3.0]),
                      "u3": np.array([0.5, 0.0])})["y"]  # fmt: skip
    np.testing.assert_array_equal(y, [-1.5, -1.0])
    with pytest.raises(ValueError, match="string of '\\+' and '-'"):
        Sum("+*")
    sat = Saturation(-1.0, [2.0, 0.5])
    np.testing.assert_array_equal(sat.outputs(0, {"u": np.array([5.0, -5.0])})["y"], [2, -1])
    with pytest.raises(ValueError, match="lower <= upper"):
        Saturation(1.0, 0.0)


def test_unit_delay_delays_by_one_sample():
    d = Diagram(step=0.1)
    d.add("t", Pulse(amplitude=1.0, start=0.2, duration=0.1))
    d.add("z", UnitDelay(-1.0))
    d.connect("t.y", "z.u")
    r = d.run(0.5)
    np.testing.assert_array_equal(r["t.y"], [0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(r["z.y"], [-1, 0, 0, 1, 0, 0])


# --------------------------------------------------------------------------- noise


def test_measurement_noise_is_seeded_pure_and_has_the_stated_statistics():
    def run(seed):
        d = Diagram(step=1e-3)
        d.add("x", Constant([1.0, -2.0]))
        d.add("sensor", MeasurementNoise([0.1, 0.5], seed, mean=[0.0, 0.2]))
        d.connect("x.y", "sensor.u")
        return d.run(20.0)["sensor.y"]

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)  # reproducible
    assert not np.array_equal(a, c)
    n = a - np.array([1.0, -2.0])
    # 20001 samples: standard errors of the mean 7e-4 and 3.5e-3; of sigma ~0.5 %
    assert abs(n[:, 0].mean()) < 5 * 7e-4 and abs(n[:, 1].mean() - 0.2) < 5 * 3.5e-3
    np.testing.assert_allclose(n.std(axis=0), [0.1, 0.5], rtol=0.025)
    assert abs(np.corrcoef(n[:-1, 0], n[1:, 0])[0, 1]) < 0.03  # white
    # the first sample is the first draw of default_rng(seed)
    first = np.random.default_rng(7).standard_normal(2)
    np.testing.assert_allclose(n[0], [0.1, 0.5] * first + [0.0, 0.2], rtol=0, atol=1e-15)
    block = MeasurementNoise(0.1, seed=1)
    block.initialize(0.0)
    u = {"u": np.zeros(1)}
    assert block.outputs(0.0, u)["y"] == block.outputs(0.0, u)["y"]  # pure
    with pytest.raises(ValueError, match="MeasurementNoise seed must be an int >= 0, None"):
        MeasurementNoise(0.1, seed=-1)


# --------------------------------------------------------------------------- drive


@pytest.mark.parametrize(
    ("mode", "u", "va"),
    [
        ("bipolar", [-7.0, -5.0, -2.5, 0.0, 1.0, 5.0, 9.0], [-6.0, -6.0, -3.0, 0.0, 1.2, 6.0, 6.0]),
        ("unipolar", [-7.0, -5.0, -2.5, 0.0, 1.0, 5.0, 9.0], [0.0, 0.0, 0.0, 0.0, 1.2, 6.0, 6.0]),
    ],
)
def test_drive_maps_command_to_six_fifths_of_the_saturated_command(mode, u, va):
    drive = Drive(mode, width=7)
    out = drive.outputs(0.0, {"u": np.array(u)})
    np.testing.assert_allclose(out["va"], va, rtol=1e-15)
    np.testing.assert_allclose(out["duty"], np.array(va) / 6.0, rtol=1e-15)
    assert drive.output_ports["va"].unit == "V"
    with pytest.raises(ValueError, match="mode must be one of"):
        Drive("tripolar")


# --------------------------------------------------------------------------- recorder


def test_recorder_records_every_tick_including_the_last_sample():
    rec = Recorder({"x": 2}, units={"x": "rad"}, sample_period=0.2)
    d = Diagram(step=0.1)
    d.add("c", Pulse(amplitude=[1.0, 2.0], start=0.3, duration=10.0, unit="rad"))
    d.add("rec", rec)
    d.connect("c.y", "rec.x")
    d.run(1.0)
    np.testing.assert_allclose(rec.time, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0], atol=1e-15)
    np.testing.assert_array_equal(rec["x"][:, 1], [0, 0, 2, 2, 2, 2])
    d.run(1.0)  # initialize clears
    assert len(rec.time) == 6


# --------------------------------------------------------------------------- linear plant


def test_linear_plant_discretisation_is_the_exact_zoh_of_scipy_expm():
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    B = np.array([[0.0], [2.0]])
    plant = LinearPlant(control.ss(A, B, [[1.0, 0.0]], 0.0))
    h = 1e-3
    Ad, Bd = plant.discretized(h)
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * h)  # Van Loan
    np.testing.assert_allclose(Ad, M[:2, :2], rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(Bd, M[:2, 2:], rtol=1e-12, atol=1e-18)
    assert plant.direct_feedthrough is False and plant.sample_period is None


def test_linear_plant_feedthrough_and_discrete_systems():
    plant = LinearPlant(control.ss(-1.0, 1.0, 1.0, 0.5))
    assert plant.direct_feedthrough is True
    plant.initialize(0.0)
    assert plant.outputs(0.0, {"u": np.array([2.0])})["y"][0] == 1.0
    dplant = LinearPlant(control.ss(0.5, 1.0, 1.0, 0.0, 0.01))
    assert dplant.sample_period == 0.01
    tf = LinearPlant.from_data(num=[1.0], den=[1.0, 1.0])
    assert tf.output_ports["y"].width == 1
    with pytest.raises(ValueError, match="either the matrices"):
        LinearPlant.from_data(A=[[1.0]], num=[1.0])


# --------------------------------------------------------------------------- arm plant


@pytest.fixture(scope="module")
def arm_modules():
    plants = pytest.importorskip("nnpid_cosim.plants")
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    return plants, ArmPlantBlock


def test_arm_block_steps_exactly_like_the_plant(arm_modules):
    plants, ArmPlantBlock = arm_modules
    block = ArmPlantBlock(payload=2.0)
    assert block.direct_feedthrough is False
    assert {k: p.width for k, p in block.output_ports.items()} == {"q": 4, "qd": 4, "i": 4}
    u = np.array([1.0, 2.0, -1.0, 0.5])
    d = Diagram(step=1e-3)
    d.add("u", Constant(u, unit="V"))
    d.add("tau", TorquePulse(amplitude=-1.0, start=0.01, duration=0.005))
    d.add("arm", block)
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    r = d.run(0.03)

    plant = plants.ArmPlant(plants.ArmParameters(payload=2.0), h=1e-3)
    x = plant.initial_state(plants.Q0_HANGING)
    qs = [x[:4]]
    for k in range(30):
        tau = np.full(4, -1.0) if 10 <= k < 15 else np.zeros(4)
        x = plant.step(x, u, tau)
        qs.append(x[:4])
    np.testing.assert_array_equal(r["arm.q"], np.array(qs))
    np.testing.assert_array_equal(r["arm.q"][0], plants.Q0_HANGING)


def test_arm_block_hangs_still_without_command(arm_modules):
    _, ArmPlantBlock = arm_modules
    d = Diagram(step=1e-3)
    d.add("zero", Constant(np.zeros(4), unit="V"))
    d.add("no_torque", Constant(np.zeros(4), unit="N m"))
    d.add("arm", ArmPlantBlock())
    d.connect("zero.y", "arm.u")
    d.connect("no_torque.y", "arm.tau_d")
    r = d.run(0.05)
    np.testing.assert_allclose(r["arm.q"], np.tile(r["arm.q"][0], (51, 1)), atol=1e-12)
    np.testing.assert_allclose(r["arm.i"], 0.0, atol=1e-9)


def test_arm_block_refuses_a_step_other_than_its_h(arm_modules):
    _, ArmPlantBlock = arm_modules
    d = Diagram(step=1e-3)
    d.add("zero", Constant(np.zeros(4), unit="V"))
    d.add("no_torque", Constant(np.zeros(4), unit="N m"))
    d.add("arm", ArmPlantBlock(h=2e-3))
    d.connect("zero.y", "arm.u")
    d.connect("no_torque.y", "arm.tau_d")
    with pytest.raises(Exception, match="built for h = 0.002 s but is stepped with h = 0.001 s"):
        d.run(0.01)
    with pytest.raises(ValueError, match="unknown plant parameters \\['gear'\\]"):
        ArmPlantBlock(parameters={"gear": 50.0})
