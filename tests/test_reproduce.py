"""End-to-end tests of ``nnpid-cosim reproduce`` and the campaign runner."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from nnpid_cosim.analysis.metrics import step_metrics_deg
from nnpid_cosim.cli import main
from nnpid_cosim.controllers import CONTROLLERS
from nnpid_cosim.scenarios import SCENARIOS
from nnpid_cosim.sweep import make_config, run_campaign

EXPECTED_COLUMNS = (
    "scenario,controller,plant,joint,seed,e_ss_deg,peak_time_s,settling_time_s,overshoot_pct,"
    "rise_time_s,iae_deg_s,max_abs_u_V,saturated_frac,rms_error_deg,max_abs_error_deg,"
    "peak_deviation_deg,recovery_time_s,tv_u_V,rms_du_V,diverged"
).split(",")
TRACE_COLUMNS = ["t"] + [f"{s}{j}" for s in "rqu" for j in range(1, 5)]  # written out: a test


def _rows(path):
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        return reader.fieldnames, list(reader)


@pytest.fixture(scope="module")
def quick_analytical(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick_analytical")
    status = main(["reproduce", "--quick", "--out", str(out), "--jobs", "2"])
    return out, status


def test_quick_reproduce_writes_every_output(quick_analytical):
    out, status = quick_analytical
    assert status == 0
    columns, rows = _rows(out / "metrics.csv")
    assert columns == EXPECTED_COLUMNS
    assert len(rows) == len(SCENARIOS) * len(CONTROLLERS) * 4
    assert {r["scenario"] for r in rows} == set(SCENARIOS)
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    assert {r["plant"] for r in rows} == {"analytical"}
    for scenario in SCENARIOS:
        for kind in ("angles", "errors"):
            png = out / f"{scenario}_{kind}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        for controller in CONTROLLERS:
            trace = out / "traces" / f"{scenario}_{controller}_seed100.csv"
            with trace.open() as handle:
                assert handle.readline().strip().split(",") == TRACE_COLUMNS
    table = (out / "table1.md").read_text()
    assert "max-load, joint 2" in table
    assert "15.50" in table and "34.45" in table  # the paper's own numbers stand beside ours
    info = json.loads((out / "run.json").read_text())
    assert info["seeds"] == [100]
    assert len(info["runs"]) == len(SCENARIOS) * len(CONTROLLERS)
    assert set(info["t_min_s"]) == set(SCENARIOS)
    assert all(r["wall_time_s"] > 0 for r in info["runs"])


def test_metrics_recomputed_from_the_traces_agree(quick_analytical):
    out, _ = quick_analytical
    _, rows = _rows(out / "metrics.csv")
    for row in rows:
        if row["controller"] not in ("pid", "nnpid-ac") or row["diverged"] == "True":
            continue
        trace = np.genfromtxt(
            out / "traces" / f"{row['scenario']}_{row['controller']}_seed{row['seed']}.csv",
            delimiter=",", names=True,
        )  # fmt: skip
        j = int(row["joint"])
        q = np.radians(trace[f"q{j}"])
        m = step_metrics_deg(trace["t"], q, math.radians(trace[f"r{j}"][-1]), u=trace[f"u{j}"])
        for column, value in (("e_ss_deg", m.e_ss), ("overshoot_pct", m.overshoot_pct),
                              ("iae_deg_s", m.iae), ("max_abs_u_V", m.max_abs_u),
                              ("peak_time_s", m.peak_time)):  # fmt: skip
            stored = float(row[column])
            assert stored == pytest.approx(value, rel=1e-4, abs=1e-6), (row, column)


def test_resume_reruns_only_the_missing_run(quick_analytical, tmp_path):
    out, _ = quick_analytical
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "traces" / "no-load_pid_seed100.csv").unlink()
    status = main(["reproduce", "--quick", "--out", str(copy), "--resume", "--no-limit",
                   "--jobs", "1"])  # fmt: skip
    assert status == 0
    info = json.loads((copy / "run.json").read_text())
    assert [(r["scenario"], r["controller"]) for r in info["runs"]] == [("no-load", "pid")]
    assert info["skipped_on_resume"] == len(SCENARIOS) * len(CONTROLLERS) - 1
    _, rows = _rows(copy / "metrics.csv")
    assert len(rows) == len(SCENARIOS) * len(CONTROLLERS) * 4
    _, original = _rows(out / "metrics.csv")
    key = lambda r: (r["scenario"], r["controller"], r["joint"])  # noqa: E731
    assert sorted(rows, key=key) == sorted(original, key=key)  # deterministic, bit for bit


def test_fmu_plant_reproduces_the_analytical_results(quick_analytical, tmp_path):
    out, _ = quick_analytical
    fmu_out = tmp_path / "fmu"
    status = main(["reproduce", "--quick", "--plant", "fmu", "--out", str(fmu_out),
                   "--scenarios", "no-load,disturbance", "--controllers", "pid,nnpid-ac",
                   "--no-limit", "--jobs", "2"])  # fmt: skip
    assert status == 0
    _, fmu_rows = _rows(fmu_out / "metrics.csv")
    assert len(fmu_rows) == 2 * 2 * 4 and {r["plant"] for r in fmu_rows} == {"fmu"}
    for scenario in ("no-load", "disturbance"):
        for controller in ("pid", "nnpid-ac"):
            name = f"{scenario}_{controller}_seed100.csv"
            a = np.genfromtxt(out / "traces" / name, delimiter=",", skip_header=1)
            f = np.genfromtxt(fmu_out / "traces" / name, delimiter=",", skip_header=1)
            assert a.shape == f.shape
            # same plant equations, same step: the angles agree to 1e-4 deg
            assert np.abs(a[:, 5:9] - f[:, 5:9]).max() < 1e-4


def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path):
    configs = [
        make_config("no-load", "pid", 100, t_end=0.05),
        make_config("no-load", "nnpid", 100, t_end=0.05, controller_options={"no_such": 1.0}),
    ]
    result = run_campaign(configs, tmp_path, jobs=1, progress=False)
    assert len(result.failures) == 1 and result.failures[0].failed
    (failure,) = json.loads((tmp_path / "failures.json").read_text())
    assert failure["controller"] == "nnpid" and failure["run_id"] == configs[1].run_id
    assert "no_such" in failure["error"] and "TypeError" in failure["traceback"]
    _, rows = _rows(tmp_path / "metrics.csv")
    assert [r["controller"] for r in rows] == ["pid"] * 4
    # the failed run is not done: resume runs it again (and only it)
    again = run_campaign(configs, tmp_path, jobs=1, progress=False, resume=True)
    assert again.skipped == 1 and [r.config.run_id for r in again.results] == [configs[1].run_id]


def test_make_config_refuses_unknown_names():
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        make_config("no-load", "lqr", 100)
    with pytest.raises(ValueError, match="unknown scenario 'moon'"):
        make_config("moon", "pid", 100)
    with pytest.raises(ValueError, match="unknown condition 'mass'; accepted: payload"):
        make_config("no-load", "pid", 100, conditions={"mass": 1.0})


def test_reproduce_rejects_unknown_subsets(capsys, tmp_path):
    status = main(["reproduce", "--out", str(tmp_path), "--controllers", "pid,lqr"])
    assert status == 2
    err = capsys.readouterr().err
    assert "unknown controller(s) lqr" in err and "nnpid-ac" in err
