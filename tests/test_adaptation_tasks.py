"""The adaptation tasks: what each does to the loop, their metrics, and that none is tuned on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.experiments.scenarios import SensorSpikeFault, run_scenario, with_overrides
from nnpid_cosim.experiments.tasks import (
    ADAPTATION_TASKS,
    MOVE_METRICS,
    REPEATED_STEPS,
    TUNING_TASKS,
    mismatch_parameters,
    move_iae_deg_s,
    run_rows,
)
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters
from nnpid_cosim.plants.motor import motor_constants


def test_the_mismatched_motor_has_the_stated_constants() -> None:
    p = ArmParameters()
    nominal = motor_constants(p.supply_voltage, p.no_load_speed, p.stall_torque,
                              p.no_load_current, 0.0, 0.0)  # fmt: skip
    f = dict(mismatch_parameters())
    changed = motor_constants(p.supply_voltage, f["no_load_speed"], f["stall_torque"],
                              f["no_load_current"], 0.0, 0.0)  # fmt: skip
    assert changed.torque_constant == pytest.approx(0.8 * nominal.torque_constant, rel=1e-12)
    assert changed.viscous_friction == pytest.approx(3.0 * nominal.viscous_friction, rel=1e-12)
    assert changed.resistance == pytest.approx(nominal.resistance, rel=1e-12)
    assert f["gear_efficiency"] == 0.8 and len(f) == 4  # the lossy gear, passed through
    assert dict(ADAPTATION_TASKS["parameter-mismatch"].plant_parameters) == f


def test_the_adaptation_tasks_are_outside_the_tuning_set() -> None:
    assert set(ADAPTATION_TASKS) == {"payload-3kg", "parameter-mismatch", "sensor-spike",
                                     "repeated-steps"}  # fmt: skip
    tuned_payloads = [max(t.payload, getattr(t.payload_change, "payload", 0.0))
                      for t in TUNING_TASKS.values()]  # fmt: skip
    assert ADAPTATION_TASKS["payload-3kg"].payload == 3.0 > max(tuned_payloads)
    for task in TUNING_TASKS.values():
        assert task.sensor_spike is None and task.plant_parameters == ()
        assert task.name not in ADAPTATION_TASKS


def test_the_mismatched_motor_runs_at_its_own_no_load_speed() -> None:
    nominal = run_scenario("no-load", "pid", seed=100, t_end=0.05)
    weak = run_scenario("parameter-mismatch", "pid", seed=100, t_end=0.05)
    # the base joint, saturated at 5 V and without gravity, turns at about the motor's
    # no-load speed over the gears: 20 % less back-EMF constant, a faster motor
    speed = lambda run: (run.q[50, 0] - run.q[20, 0]) / 0.03  # noqa: E731
    assert np.all(np.abs(nominal.u[20:51, 0]) == 5.0) and np.all(np.abs(weak.u[20:51, 0]) == 5.0)
    expected = dict(mismatch_parameters())["no_load_speed"] / ArmParameters().no_load_speed
    assert speed(weak) / speed(nominal) == pytest.approx(expected, rel=0.03)


def test_the_spike_offsets_only_the_measurement_for_its_20_ms() -> None:
    task = with_overrides("sensor-spike", sensor_spike=SensorSpikeFault(0.1, 0.02, 10.0))
    for mode in ("normal", "accelerated"):
        run = run_scenario(task, "pid", seed=100, t_end=0.2, mode=mode)
        offset = np.degrees(run.y - run.q)
        during = (run.time >= 0.1 - 1e-9) & (run.time < 0.12 - 1e-9)
        assert np.count_nonzero(during) == 20
        np.testing.assert_allclose(offset[during], 10.0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(offset[~during], 0.0, rtol=0, atol=1e-12)


def test_repeated_steps_reference_and_the_iae_per_move() -> None:
    run = run_scenario("repeated-steps", "pid", seed=100, t_end=3.0)
    for t, target in ((0.0, Q_REF), (1.499, Q_REF), (1.5, Q0_HANGING), (2.999, Q0_HANGING)):
        k = int(np.argmin(np.abs(run.time - t)))
        np.testing.assert_allclose(run.r[k], target, rtol=0, atol=1e-12)
    rows = run_rows(run)
    err = np.degrees(np.abs(run.r - run.q))
    first = run.time < 1.5 - 1e-9
    assert rows[1]["iae_move1_deg_s"] == pytest.approx(np.trapezoid(err[first, 1], run.time[first]))
    assert rows[1]["iae_move2_deg_s"] > 0
    # a 3 s run does not cover moves 3-5: NaN; the step-only columns do not apply
    assert all(math.isnan(rows[1][m]) for m in MOVE_METRICS[2:])
    assert math.isnan(rows[1]["settling_time_s"]) and math.isnan(rows[1]["iae_deg_s"])
    assert ADAPTATION_TASKS["repeated-steps"].t_end == REPEATED_STEPS.hold * 5 == 7.5


def test_move_iae_by_hand() -> None:
    t = np.arange(0, 7.5 + 1e-9, 0.5)
    r = np.zeros((t.size, 1))
    q = np.full((t.size, 1), np.radians(-2.0))  # |r - q| = 2 deg everywhere
    moves = move_iae_deg_s(t, r, q)
    # samples 0, 0.5, 1.0 of move 1: 2 deg over 1 s; the last interval belongs to move 2
    assert [m[0] for m in moves] == pytest.approx([2.0] * 5)
    assert all(math.isnan(m[0]) for m in move_iae_deg_s(t[:8], r[:8], q[:8])[2:])


def test_metrics_of_the_other_adaptation_tasks() -> None:
    heavy = run_rows(run_scenario("payload-3kg", "pid", seed=100, t_end=0.5))
    assert heavy[1]["max_abs_u_V"] == pytest.approx(5.0)
    assert math.isnan(heavy[1]["peak_deviation_deg"])  # no event
    assert all(math.isnan(heavy[1][m]) for m in MOVE_METRICS)


def test_bad_spikes_step_sequences_and_lookaheads_are_refused() -> None:
    from nnpid_cosim.blocks.references import StepSequence
    from nnpid_cosim.controllers import NNPIDAC

    with pytest.raises(ValueError, match="SensorSpikeFault duration must be > 0 s"):
        SensorSpikeFault(2.0, 0.0, 10.0)
    with pytest.raises(ValueError, match="SensorSpikeFault amplitude_deg must be finite"):
        SensorSpikeFault(2.0, 0.02, math.nan)
    with pytest.raises(ValueError, match="StepSequence moves must be an integer >= 1, got 0"):
        StepSequence(1.5, 0)
    with pytest.raises(ValueError, match=r"StepSequence hold \(s\) must be finite and > 0"):
        StepSequence(-1.0, 5)
    with pytest.raises(ValueError, match="need a finite horizon >= 0 samples"):
        NNPIDAC(horizon=-1.0)
    NNPIDAC(horizon=0.0)  # H = 0: the lookahead off, accepted


def test_a_campaign_runs_the_repeated_steps_for_all_five_moves():
    # the protocol's default length (5 s) stands for the task's own, 7.5 s: every move is
    # measured; a length given explicitly is kept
    from nnpid_cosim.constants import DURATION
    from nnpid_cosim.experiments.sweep import make_config

    assert make_config("repeated-steps", "pid", 100).t_end == 7.5
    assert make_config("repeated-steps", "pid", 100, t_end=DURATION).t_end == 7.5
    assert make_config("no-load", "pid", 100).t_end == DURATION
    assert make_config("repeated-steps", "pid", 100, t_end=3.0).t_end == 3.0
