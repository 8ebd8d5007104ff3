"""Faults the plant can meet: the fault blocks, the plant's payload input, the scenario
options, and every controller under every fault -- each run completes or is marked
diverged, with its metrics, and the fault is visible in its traces."""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Constant, PayloadChange, Port, SensorDropout, StuckActuator
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.controllers import CONTROLLERS
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.experiments.scenarios import (
    SCENARIOS,
    PayloadChangeFault,
    Scenario,
    SensorDropoutFault,
    StuckActuatorFault,
    build_diagram,
    run_scenario,
    with_overrides,
)
from nnpid_cosim.experiments.sweep import make_config, run_campaign
from nnpid_cosim.experiments.tasks import run_rows

H = 1e-3


class Ramp(Block):
    """y = slope * t (a signal that keeps changing; in V, so that it may feed an actuator)."""

    def __init__(self, slope=(1.0, 2.0, 3.0, 4.0)) -> None:
        self.slope = np.asarray(slope, dtype=float)
        self.output_ports = {"y": Port(self.slope.size, "V")}

    def outputs(self, t, inputs):
        return {"y": self.slope * t}


def _through(block: Block, t_end: float = 0.02):
    d = Diagram(step=H)
    d.add("src", Ramp())
    d.add("fault", block)
    d.connect("src.y", "fault.u")
    return d.run(t_end)


def _window(t: np.ndarray, start: float, end: float) -> np.ndarray:
    return (t >= start - 1e-12) & (t < end - 1e-12)


# --------------------------------------------------------------------------- blocks


def test_sensor_dropout_freezes_the_chosen_channels_at_the_start_value():
    r = _through(SensorDropout(0.005, 0.007, width=4, channels=[2, 4]))
    t, u, y = r.time, r["src.y"], r["fault.y"]
    inside = _window(t, 0.005, 0.012)
    assert inside.sum() == 7
    np.testing.assert_array_equal(y[~inside], u[~inside])
    np.testing.assert_array_equal(y[inside][:, [0, 2]], u[inside][:, [0, 2]])
    np.testing.assert_allclose(y[inside][:, [1, 3]], [[2 * 0.005, 4 * 0.005]] * 7, rtol=1e-12)
    # a second run starts afresh (the held value is state, reset by initialize)
    again = _through(SensorDropout(0.005, 0.007, width=4, channels=[2, 4]))
    np.testing.assert_array_equal(again["fault.y"], y)


def test_sensor_dropout_for_ever_and_purity():
    block = SensorDropout(0.004, math.inf, width=4)
    r = _through(block)
    t, y = r.time, r["fault.y"]
    assert (y[t >= 0.004 - 1e-12] == y[4]).all() and y[4][3] == pytest.approx(0.016)
    u = {"u": np.arange(4.0)}
    assert np.array_equal(block.outputs(0.01, u)["y"], block.outputs(0.01, u)["y"])


def test_stuck_actuator_holds_the_chosen_channels_at_the_value():
    r = _through(StuckActuator(0.003, 0.004, value=-5.0, width=4, channels=[3]))
    t, u, y = r.time, r["src.y"], r["fault.y"]
    inside = _window(t, 0.003, 0.007)
    assert inside.sum() == 4
    assert (y[inside, 2] == -5.0).all()
    np.testing.assert_array_equal(y[~inside], u[~inside])
    np.testing.assert_array_equal(np.delete(y, 2, axis=1), np.delete(u, 2, axis=1))
    per_channel = _through(StuckActuator(0.0, math.inf, value=[5.0, -5.0, 1.0, 0.0], width=4))
    assert (per_channel["fault.y"] == [5.0, -5.0, 1.0, 0.0]).all()


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda: SensorDropout(0.1, 0.0), "SensorDropout duration must be > 0 s"),
        (lambda: SensorDropout(0.1, -1.0), "SensorDropout duration must be > 0 s"),
        (lambda: SensorDropout(math.nan, 1.0), "SensorDropout start must be a finite time"),
        (lambda: SensorDropout("1 s", 1.0), "SensorDropout start must be a number of seconds"),
        (lambda: SensorDropout(0.1, 1.0, width=4, channels=[5]),
         r"SensorDropout channels are 1-based element numbers in 1..4, got \[5\]"),
        (lambda: StuckActuator(0.1, 1.0, width=4, channels=[0]),
         "StuckActuator channels are 1-based element numbers in 1..4"),
        (lambda: StuckActuator(0.1, 1.0, value=math.nan), "StuckActuator value must be finite"),
        (lambda: StuckActuator(0.1, 1.0, value=[1.0, 2.0], width=4),
         "StuckActuator value has 2 elements, expected 4"),
        (lambda: PayloadChange(1.0, 60.0), r"PayloadChange payload = 60.0 kg is out of range; "
         r"accepted: \[0, 50\] kg"),
        (lambda: PayloadChange(1.0, 1.0, initial=-1.0), "PayloadChange initial = -1.0 kg"),
        (lambda: PayloadChange(math.inf, 1.0), "PayloadChange time must be a finite number"),
    ],
)  # fmt: skip
def test_fault_settings_are_checked(make, expected):
    with pytest.raises(ValueError, match=expected):
        make()


# --------------------------------------------------------------------------- payload input


def _arm_run(plant: ArmPlantBlock, payload: Block | None = None, t_end: float = 0.3):
    d = Diagram(step=H)
    d.add("u", Constant([2.0, 5.0, -3.0, 1.0], unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", plant)
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    if payload is not None:
        d.add("load", payload)
        d.connect("load.y", "arm.payload")
    return d.run(t_end)["arm.q"]


def test_the_payload_input_steps_the_plant_with_the_payload_of_each_step():
    light, heavy = _arm_run(ArmPlantBlock(payload=0.0)), _arm_run(ArmPlantBlock(payload=2.0))
    from_start = _arm_run(ArmPlantBlock(payload_input=True), PayloadChange(0.0, 2.0))
    np.testing.assert_array_equal(from_start, heavy)
    changed = _arm_run(ArmPlantBlock(payload_input=True), PayloadChange(0.1, 2.0))
    np.testing.assert_array_equal(changed[:101], light[:101])  # t <= 0.1 s: the light arm
    assert np.abs(changed[150:] - light[150:]).max() > 1e-3  # then the load pulls it down
    assert not np.array_equal(changed[150:], heavy[150:])
    block = ArmPlantBlock(payload_input=True)
    assert block.input_ports["payload"] == Port(1, "kg", "payload at the tip")
    assert "payload" not in ArmPlantBlock().input_ports  # default unchanged


# --------------------------------------------------------------------------- scenarios

DROPOUT = SensorDropoutFault(start=0.3, duration=0.3, joints=(2,))
STUCK = StuckActuatorFault(start=0.3, duration=0.2, value=5.0, joints=(1,))
PAYLOAD = PayloadChangeFault(time=0.5, payload=2.0)
FAULTS = {"sensor_dropout": DROPOUT, "stuck_actuator": STUCK, "payload_change": PAYLOAD}
T_END = 0.8


def test_the_paper_scenarios_have_no_faults_and_the_same_blocks():
    for scenario in SCENARIOS.values():
        assert (scenario.sensor_dropout, scenario.stuck_actuator, scenario.payload_change) == (
            None, None, None,
        )  # fmt: skip
    assert list(build_diagram("no-load", "pid").blocks) == [
        "reference", "controller", "plant", "disturbance",
    ]  # fmt: skip
    assert list(build_diagram("sensor-noise", "pid").blocks)[-1] == "sensor"


def test_fault_options_are_checked_and_wired():
    with pytest.raises(ValueError, match="joints must be a non-empty tuple of joint numbers 1..4"):
        SensorDropoutFault(joints=(0,))
    with pytest.raises(ValueError, match="StuckActuatorFault: value must be a finite voltage"):
        StuckActuatorFault(value=math.inf)
    with pytest.raises(ValueError, match="stuck_actuator must be a StuckActuatorFault or None"):
        Scenario("x", "bad", stuck_actuator=DROPOUT)
    faulty = with_overrides("sensor-noise", **FAULTS)
    d = build_diagram(faulty, "pid")
    links = {str(c) for c in d.connections}
    assert {"plant.q -> sensor.u", "sensor.y -> dropout.u", "dropout.y -> controller.y",
            "controller.u -> actuator.u", "actuator.y -> plant.u",
            "payload.y -> plant.payload"} <= links  # fmt: skip
    with pytest.raises(ValueError, match="payload_change needs plant='analytical'; the FMU's "
                       "payload is a fixed parameter"):  # fmt: skip
        build_diagram(with_overrides("no-load", payload_change=PAYLOAD), "pid", plant="fmu")


@pytest.fixture(scope="module")
def baselines():
    return {c: run_scenario("no-load", c, t_end=T_END) for c in CONTROLLERS}


def _metrics(run, fault: str) -> list[dict]:
    return run_rows(run)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("fault", sorted(FAULTS))
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_controller_under_every_fault_is_reported(controller, fault, baselines):
    run = run_scenario(with_overrides("no-load", **{fault: FAULTS[fault]}), controller,
                       t_end=T_END)  # fmt: skip
    base = baselines[controller]
    assert not run.failed, run.error
    rows = _metrics(run, fault)
    assert len(rows) == 4 and all(r["diverged"] == run.diverged for r in rows)
    if run.diverged:  # reported with its time, metrics NaN
        assert "at t = " in run.error and all(math.isnan(r["iae_deg_s"]) for r in rows)
        return
    assert len(run.time) == len(base.time) == round(T_END / H) + 1
    assert all(math.isfinite(r["iae_deg_s"]) and math.isfinite(r["max_abs_u_V"]) for r in rows)
    t = run.time
    if fault == "sensor_dropout":
        inside = _window(t, 0.3, 0.6)
        assert (run.y[inside, 1] == run.q[np.argmax(inside), 1]).all()  # frozen at q(0.3 s)
        np.testing.assert_array_equal(run.y[:, [0, 2, 3]], run.q[:, [0, 2, 3]])
        np.testing.assert_array_equal(run.q[t <= 0.3 + 1e-9], base.q[t <= 0.3 + 1e-9])
        assert not np.array_equal(run.u[inside], base.u[inside])  # the controller saw it
    elif fault == "stuck_actuator":
        inside = _window(t, 0.3, 0.5)
        assert (run.u_applied[inside, 0] == 5.0).all()
        np.testing.assert_array_equal(run.u_applied[~inside], run.u[~inside])
        np.testing.assert_array_equal(run.u_applied[:, 1:], run.u[:, 1:])
        assert np.abs(run.q[t > 0.5, 0] - base.q[t > 0.5, 0]).max() > 1e-3
    else:
        before = t <= 0.5 + 1e-9
        np.testing.assert_array_equal(run.q[before], base.q[before])
        assert np.abs(run.q[t > 0.6] - base.q[t > 0.6]).max() > 1e-4
    assert rows != _metrics(base, fault)  # the fault shows in the metrics too


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_a_campaign_under_a_fault_writes_every_controllers_metrics(tmp_path, fault):
    configs = [make_config("no-load", c, 100, t_end=0.5, faults={fault: FAULTS[fault]})
               for c in CONTROLLERS]  # fmt: skip
    result = run_campaign(configs, tmp_path, jobs=1, progress=False)
    assert result.failures == []
    with open(tmp_path / "metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 4 * len(CONTROLLERS)
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    for r in rows:
        assert r["diverged"] in ("True", "False")
        if r["diverged"] == "False":
            assert math.isfinite(float(r["iae_deg_s"]))
    assert len(list((tmp_path / "traces").glob("*.csv"))) == len(CONTROLLERS)


def test_with_overrides_keeps_the_fault_dataclasses_hashable():
    config = make_config("no-load", "pid", 1, faults={"stuck_actuator": STUCK})
    assert hash(config) == hash(replace(config))
    assert config.run_id != make_config("no-load", "pid", 1).run_id  # the fault is the run's
