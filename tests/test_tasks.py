"""The tasks beyond the paper's scenarios: their references, and no actuator saturation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.blocks.references import quintic_profile
from nnpid_cosim.experiments.scenarios import SCENARIOS, Scenario, run_scenario
from nnpid_cosim.plants import Q0_HANGING, Q_REF


@pytest.mark.parametrize("controller", ["pid", "pid-tuned"])
def test_small_step_stays_inside_the_drive_range(controller):
    run = run_scenario("small-step", controller, seed=0)
    assert not run.diverged
    np.testing.assert_allclose(run.r[0], Q0_HANGING + math.radians(5.0))
    assert np.max(np.abs(run.u)) < 4.9  # never at the 5 V limit
    assert np.max(np.abs(np.degrees(run.r[-1] - run.q[-1]))) < 0.1


def test_point_to_point_reference_is_the_quintic_from_q0_to_q_ref():
    run = run_scenario("point-to-point", "pid-tuned", seed=0, t_end=1.5)
    for k in (0, 250, 500, 900, 1000, 1400):
        s = quintic_profile(run.time[k] / 1.0)[0]
        np.testing.assert_allclose(run.r[k], Q0_HANGING + (Q_REF - Q0_HANGING) * s, atol=1e-12)
    np.testing.assert_allclose(run.q[0], Q0_HANGING, atol=1e-12)
    assert np.max(np.abs(run.u)) < 4.9


def test_sine_tracking_reference_and_start():
    run = run_scenario("sine-tracking", "pid-tuned", seed=0, t_end=2.0)
    expected = Q_REF + math.radians(10.0) * np.sin(2 * np.pi * 0.5 * run.time)[:, None]
    np.testing.assert_allclose(run.r, expected, atol=1e-12)
    np.testing.assert_allclose(run.q[0], Q_REF, atol=1e-12)


def test_payload_change_holds_q_ref_and_deviates_only_after_the_change():
    run = run_scenario("payload-change", "pid-tuned", seed=0, t_end=3.5)
    np.testing.assert_array_equal(run.r, np.broadcast_to(Q_REF, run.r.shape))
    err = np.degrees(np.abs(run.r - run.q))
    before = (run.time > 1.5) & (run.time < 2.5)
    after = (run.time > 2.5) & (run.time < 3.0)
    assert err[before].max() < 0.05  # settled on the gravity load before the change
    assert err[after, 1].max() > 5 * err[before, 1].max()  # joint 2 feels the 2 kg


def test_scenario_rejects_a_reference_of_the_wrong_kind():
    with pytest.raises(ValueError, match="reference must be a QuinticMove or SineWave"):
        Scenario("bad", "bad", reference="quintic")


def test_existing_scenarios_keep_the_constant_step():
    for name in ("no-load", "disturbance", "max-load", "sensor-noise"):
        assert SCENARIOS[name].reference is None


def test_tasks_are_found_by_name_and_the_tuning_variants_differ_from_them():
    from nnpid_cosim.experiments.scenarios import get_scenario
    from nnpid_cosim.experiments.tasks import ADAPTATION_TASKS, TASKS, TUNING_TASKS

    assert set(TASKS) == {"small-step", "point-to-point", "sine-tracking", "payload-change",
                          *ADAPTATION_TASKS}  # fmt: skip
    assert not set(TASKS) & set(SCENARIOS)
    for name, task in TASKS.items():
        assert get_scenario(name) is task
        if name in ADAPTATION_TASKS:
            continue  # evaluation only: no tuning variant
        variant = TUNING_TASKS[f"{name}-tune"]
        assert (variant.q_ref, variant.reference, variant.payload_change) != (
            task.q_ref, task.reference, task.payload_change,
        )  # fmt: skip
    with pytest.raises(ValueError, match="tasks: small-step, point-to-point"):
        get_scenario("moon")


def test_tracking_metrics_apply_where_they_suit_and_are_nan_elsewhere():
    from nnpid_cosim.experiments.tasks import MOVE_METRICS, TRACKING_METRICS, tracking_metric_rows

    run = run_scenario("payload-change", "pid-tuned", seed=0, t_end=4.0)
    rows = tracking_metric_rows("payload-change", run.time, run.r, run.q, run.u)
    assert [list(r) for r in rows] == [list(TRACKING_METRICS + MOVE_METRICS)] * 4
    assert all(math.isnan(r[m]) for r in rows for m in MOVE_METRICS)
    err = np.degrees(np.abs(run.q - run.r))
    after = run.time >= 2.5
    for j, row in enumerate(rows):
        assert math.isnan(row["rms_error_deg"]) and math.isnan(row["max_abs_error_deg"])
        assert row["peak_deviation_deg"] == pytest.approx(err[after, j].max())
        assert row["tv_u_V"] == pytest.approx(np.abs(np.diff(run.u[:, j])).sum())
    assert 0 < rows[1]["recovery_time_s"] < 1.5  # joint 2 leaves the 1.2 deg band, comes back
    sine = run_scenario("sine-tracking", "pid-tuned", seed=0, t_end=1.0)
    rows = tracking_metric_rows("sine-tracking", sine.time, sine.r, sine.q, sine.u)
    e = np.degrees(sine.q - sine.r)
    assert rows[2]["rms_error_deg"] == pytest.approx(np.sqrt(np.mean(e[:, 2] ** 2)))
    assert math.isnan(rows[2]["peak_deviation_deg"]) and math.isnan(rows[2]["recovery_time_s"])


def test_metrics_rows_carry_the_tracking_columns_and_nan_where_they_do_not_apply():
    from nnpid_cosim.analysis.registry import METRICS_CSV_COLUMNS
    from nnpid_cosim.experiments.tasks import run_rows

    hold = run_rows(run_scenario("payload-change", "pid-tuned", seed=0, t_end=3.0))
    assert all(tuple(k for k in row if k in METRICS_CSV_COLUMNS) == METRICS_CSV_COLUMNS
               for row in hold)  # fmt: skip
    for col in ("e_ss_deg", "settling_time_s", "overshoot_pct", "rms_error_deg"):
        assert math.isnan(hold[1][col])
    assert hold[1]["peak_deviation_deg"] > 0.5 and hold[1]["iae_deg_s"] > 0
    step = run_rows(run_scenario("no-load", "pid-tuned", seed=0, t_end=1.0))
    assert math.isnan(step[0]["rms_error_deg"]) and math.isnan(step[0]["recovery_time_s"])
    assert step[0]["tv_u_V"] > 0 and step[0]["settling_time_s"] > 0


def test_the_disturbance_instant_comes_from_the_run_and_a_short_run_has_no_event():
    from nnpid_cosim.experiments.scenarios import TorqueDisturbance as Pulse
    from nnpid_cosim.experiments.scenarios import with_overrides
    from nnpid_cosim.experiments.tasks import tracking_metric_rows

    moved = with_overrides("disturbance", disturbance=Pulse(-10.0, 0.6, 0.05))
    run = run_scenario(moved, "pid-tuned", seed=0, t_end=1.5)
    rows = tracking_metric_rows("disturbance", run.time, run.r, run.q, run.u, tau_d=run.tau_d)
    after = run.time >= 0.6
    err = np.degrees(np.abs(run.q - run.r))
    assert rows[1]["peak_deviation_deg"] == pytest.approx(err[after, 1].max())
    short = run_scenario("disturbance", "pid-tuned", seed=0, t_end=0.2)
    rows = tracking_metric_rows("disturbance", short.time, short.r, short.q, short.u,
                                tau_d=short.tau_d)  # fmt: skip
    assert all(math.isnan(r["peak_deviation_deg"]) for r in rows)
    assert all(math.isnan(r["recovery_time_s"]) for r in rows)
