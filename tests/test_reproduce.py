"""End-to-end tests of ``nnpid-cosim reproduce`` and the campaign runner."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy import stats

from nnpid_cosim.analysis.claims import evaluate_claims
from nnpid_cosim.analysis.metrics import step_metrics_deg
from nnpid_cosim.analysis.statistics import ALPHA, COMPARISON_COLUMNS
from nnpid_cosim.analysis.tables import load_metrics
from nnpid_cosim.cli import main
from nnpid_cosim.commands.reproduce import seed_independent
from nnpid_cosim.controllers import CONTROLLERS
from nnpid_cosim.experiments.ablations import CLAIM_VARIANTS
from nnpid_cosim.experiments.reproduction import QUICK_REPLICATES
from nnpid_cosim.experiments.scenarios import SCENARIOS
from nnpid_cosim.experiments.sweep import make_config, run_campaign
from nnpid_cosim.experiments.sweep.worker import run_config
from nnpid_cosim.experiments.tasks import TASKS
from nnpid_cosim.experiments.tuning import TUNING_JSON
from nnpid_cosim.experiments.tuning.replicates import load_replicates

ALL_SCENARIOS = {**SCENARIOS, **TASKS}
#: seed-independent runs (a fixed-gain PID without noise) run once per scenario
N_RUNS_QUICK = len(ALL_SCENARIOS) * len(CONTROLLERS)

EXPECTED_COLUMNS = (
    "scenario,controller,plant,joint,seed,e_ss_deg,peak_time_s,settling_time_s,overshoot_pct,"
    "rise_time_s,iae_deg_s,max_abs_u_V,saturated_frac,rms_error_deg,max_abs_error_deg,"
    "peak_deviation_deg,recovery_time_s,tv_u_V,rms_du_V,iae_move1_deg_s,iae_move2_deg_s,"
    "iae_move3_deg_s,iae_move4_deg_s,iae_move5_deg_s,critic_share,negative_kp_time_s,diverged"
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
    assert len(rows) == N_RUNS_QUICK * 4
    assert {r["scenario"] for r in rows} == set(ALL_SCENARIOS)
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    assert {r["plant"] for r in rows} == {"analytical"}
    for scenario in ALL_SCENARIOS:
        for kind in ("angles", "errors", "u"):
            png = out / "figures" / f"{scenario}_{kind}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert png.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
        for controller in CONTROLLERS:
            trace = out / "traces" / f"{scenario}_{controller}_seed100.csv"
            with trace.open() as handle:
                assert handle.readline().strip().split(",") == TRACE_COLUMNS
    table = (out / "table1.md").read_text()
    assert "max-load, joint 2" in table
    assert "15.50" in table and "34.45" in table  # the paper's own numbers stand beside ours
    assert (out / "figures" / "gains.pdf").read_bytes()[:5] == b"%PDF-"
    report = (out / "report.md").read_text()
    for link in ("table1.md", "claims.md", "comparisons.csv", "figures/gains.png",
                 "figures/max-load_u.png"):  # fmt: skip
        assert f"]({link})" in report
    info = json.loads((out / "run.json").read_text())
    assert info["seeds"] == [100]
    # every scenario x controller, and the rule claim's variant on no-load and max-load
    assert len(info["runs"]) == N_RUNS_QUICK
    assert {r["controller"] for r in info["runs"]} == set(CONTROLLERS)
    # (in the order they finished)
    # the claim variants on no-load and max-load, then the runs of the tuned pairs
    variant_runs = [r for r in info["variant_runs"] if r["controller"] in CLAIM_VARIANTS]
    assert sorted((r["scenario"], r["controller"]) for r in variant_runs) == sorted(
        (s, v) for s in ("max-load", "no-load") for v in CLAIM_VARIANTS)  # fmt: skip
    pair_runs = sum(p["runs"] for p in info["settings_replicates"])
    assert len(info["variant_runs"]) == len(variant_runs) + pair_runs
    # the steps from rest
    assert set(info["t_min_s"]) == set(SCENARIOS) | {
        "small-step",
        "payload-3kg",
        "parameter-mismatch",
        "sensor-spike",
    }
    record = load_replicates(TUNING_JSON)  # --quick: the first replicate of each setting
    assert [(p["setting"], p["replicate"]) for p in info["settings_replicates"]] == [
        (s, k)
        for s in ("paper", "projected")
        for k in range(min(QUICK_REPLICATES, max(map(len, record[s].values()))))
    ]
    assert all(r["wall_time_s"] > 0 for r in info["runs"])


def test_quick_disturbance_is_inside_the_run(quick_analytical):
    """The pulse at 2 s happens in a quick run: the traces equal no-load's before it and
    differ after it (the quick run used to end as the pulse started)."""
    out, _ = quick_analytical
    for controller in ("pid", "nnpid-ac"):
        a = np.genfromtxt(out / "traces" / f"no-load_{controller}_seed100.csv", delimiter=",",
                          names=True)  # fmt: skip
        b = np.genfromtxt(out / "traces" / f"disturbance_{controller}_seed100.csv",
                          delimiter=",", names=True)  # fmt: skip
        assert a["t"][-1] == pytest.approx(3.0) and b["t"][-1] == pytest.approx(3.0)
        before, after = a["t"] < 2.0, a["t"] > 2.05
        q = [f"q{j}" for j in range(1, 5)]
        for name in q:
            np.testing.assert_array_equal(a[name][before], b[name][before])
        gap = max(np.max(np.abs(a[name][after] - b[name][after])) for name in q)
        assert gap > 0.05, controller  # deg: the pulse moves the arm visibly
    _, rows = _rows(out / "metrics.csv")
    peak = {r["controller"]: float(r["peak_deviation_deg"]) for r in rows
            if r["scenario"] == "disturbance" and r["joint"] == "2"}  # fmt: skip
    assert all(v > 0.05 for v in peak.values()), peak


def test_seed_independent_runs_do_not_depend_on_the_seed():
    assert seed_independent("pid", "no-load") and seed_independent("pid-tuned", "small-step")
    assert not seed_independent("pid", "sensor-noise")  # the noise is seeded
    assert seed_independent("nnpid", "no-load")  # the PID warm start: nothing random
    assert not seed_independent("nnpid-ac", "no-load")  # random initial weights
    runs = {(c, s): run_config(make_config("no-load", c, s, t_end=0.3))
            for c in ("pid", "nnpid", "nnpid-ac") for s in (100, 101)}  # fmt: skip
    for c in ("pid", "nnpid"):
        same = json.dumps(runs[(c, 100)].rows), json.dumps(runs[(c, 101)].rows)
        assert same[0] == same[1]  # bit for bit (json: NaN == NaN)
    other = json.dumps(runs[("nnpid-ac", 100)].rows), json.dumps(runs[("nnpid-ac", 101)].rows)
    assert other[0] != other[1]


@pytest.fixture(scope="module")
def six_seeds(tmp_path_factory):
    """Six seeds (the fewest at which a signed-rank p can fall below 5 %), one scenario."""
    out = tmp_path_factory.mktemp("six_seeds")
    status = main(["reproduce", "--quick", "--seeds", "6", "--out", str(out), "--jobs", "2",
                   "--scenarios", "max-load", "--controllers", "pid,ckf-nnpid,nnpid-ac",
                   "--no-limit"])  # fmt: skip
    return out, status


def test_comparisons_csv_columns_and_verdicts_follow_from_the_metrics(six_seeds):
    out, status = six_seeds
    assert status == 0
    columns, rows = _rows(out / "comparisons.csv")
    assert columns == (
        "scenario,joint,metric,controller,baseline,median_diff,ci_low,ci_high,"
        "p_value,p_holm,verdict,tost_p,effect_size,setting,replicate"
    ).split(",")
    # the registered settings, and every setting of the tuning record (--quick: its first
    # replicate; tests/test_reproduce_settings.py runs every replicate)
    record = load_replicates(TUNING_JSON)
    assert {(r["setting"], r["replicate"]) for r in rows} == {("registered", "")} | {
        (s, str(k))
        for s, by in record.items()
        for k in range(min(QUICK_REPLICATES, max(map(len, by.values()))))
    }
    assert tuple(columns) == COMPARISON_COLUMNS
    metrics = load_metrics(out / "metrics.csv")

    def values(ctrl, joint, metric):
        sel = sorted((r for r in metrics if r["controller"] == ctrl and r["joint"] == joint),
                     key=lambda r: r["seed"])  # fmt: skip
        return np.array([math.inf if (r["diverged"] or math.isnan(r[metric])) else r[metric]
                         for r in sel])  # fmt: skip

    assert {r["baseline"] for r in rows} == {"pid", "ckf-nnpid"}
    assert {r["controller"] for r in rows} == {"nnpid-ac"}
    checked = 0
    for r in rows:
        if r["setting"] != "registered":  # a tuned pair's rows compare its own runs
            continue
        x = values("nnpid-ac", int(r["joint"]), r["metric"])
        y = values(r["baseline"], int(r["joint"]), r["metric"])
        assert len(x) == 6 and len(y) == (1 if r["baseline"] == "pid" else 6)
        d = x - y  # a seed-independent PID: its one value against every seed
        if np.all(np.isfinite(d)) and np.any(d != 0):
            p = stats.wilcoxon(d, zero_method="wilcox").pvalue
            assert float(r["p_value"]) == pytest.approx(p, rel=1e-4)
            assert float(r["median_diff"]) == pytest.approx(np.median(d), rel=1e-4, abs=1e-9)
            checked += 1
        # Holm: never below the raw p, never above m * p; the verdict from p_holm and sign
        assert float(r["p_holm"]) >= float(r["p_value"]) - 1e-12
        # equivalent first (the Holm-corrected TOST p, never below the raw one), then the
        # difference test
        if r["verdict"] == "equivalent":
            assert float(r["tost_p"]) < ALPHA
        elif float(r["p_holm"]) < ALPHA:
            assert r["verdict"] == ("better" if float(r["median_diff"]) < 0 else "worse")
        else:
            assert r["verdict"] == "indistinguishable"
    assert checked > 20


def test_claims_are_generated_from_the_runs_data(six_seeds):
    out, _ = six_seeds
    text = (out / "claims.md").read_text()
    claims = json.loads((out / "claims.json").read_text())
    _, comparisons = _rows(out / "comparisons.csv")
    for r in comparisons:
        for k in ("median_diff", "ci_low", "ci_high", "p_value", "p_holm"):
            r[k] = float(r[k])
    _, variant = _rows(out / "ablations" / "comparisons.csv")
    assert {r["baseline"] for r in variant} == set(CLAIM_VARIANTS)
    again = evaluate_claims(comparisons, load_metrics(out / "metrics.csv"),
                            variant_comparisons=variant)  # fmt: skip
    assert [c["verdict"] for c in claims] == [c.verdict for c in again]
    for c in claims:
        assert f"| {c['spec']['statement']} | **{c['verdict']}** |" in text
    # with six seeds and a Holm family of 4 joints x 2 baselines nothing is significant
    by_key = {c["spec"]["key"]: c["verdict"] for c in claims}
    assert by_key["max-load-e_ss_deg"] in ("not distinguishable", "not supported")
    assert by_key["no-load"] == "not tested"  # not run here


def test_metrics_recomputed_from_the_traces_agree(quick_analytical):
    out, _ = quick_analytical
    _, rows = _rows(out / "metrics.csv")
    for row in rows:
        if (row["controller"] not in ("pid", "nnpid-ac") or row["diverged"] == "True"
                or row["scenario"] not in SCENARIOS):  # the tasks' steps are not steps  # fmt: skip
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
    before = json.loads((out / "run.json").read_text())
    n_total = before["runs"] + before["variant_runs"]
    status = main(["reproduce", "--quick", "--out", str(copy), "--resume", "--no-limit",
                   "--jobs", "1"])  # fmt: skip
    assert status == 0
    info = json.loads((copy / "run.json").read_text())
    assert [(r["scenario"], r["controller"]) for r in info["runs"]] == [("no-load", "pid")]
    assert info["skipped_on_resume"] == len(n_total) - 1
    _, rows = _rows(copy / "metrics.csv")
    assert len(rows) == N_RUNS_QUICK * 4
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


def test_ablations_run_every_variant_and_report_the_divergence(tmp_path):
    from nnpid_cosim.experiments.ablations import VARIANTS
    from nnpid_cosim.traces import read_trace

    argv = ["reproduce", "--quick", "--ablations", "--out", str(tmp_path), "--jobs", "2",
            "--scenarios", "no-load", "--controllers", "nnpid-ac", "--no-limit"]  # fmt: skip
    status = main(argv)
    assert status == 0
    _, rows = _rows(tmp_path / "ablations" / "metrics.csv")
    assert {r["controller"] for r in rows} == set(VARIANTS)
    text = (tmp_path / "ablations.md").read_text()
    for name in VARIANTS:
        assert f"## {name}" in text
    # the paper-literal setting leaves the task; when, from its own trace
    info = json.loads((tmp_path / "run.json").read_text())
    (literal,) = [r for r in info["variant_runs"] if r["controller"] == "nnpid-ac-paper-literal"]
    trace = read_trace(tmp_path / "ablations" / "traces" / f"{literal['run_id']}.csv")
    err = np.degrees(np.abs(trace["r"] - trace["q"])).max(axis=1)
    first = float(trace["t"][np.flatnonzero(err > 90.0)[0]])
    section = text.split("## nnpid-ac-paper-literal")[1]
    assert "1/1 runs leave the task" in section
    assert f"first crossing at {first:.3f}-{first:.3f} s" in section
    registered = text.split("## nnpid-ac-ckf3")[1].split("## ")[0]
    assert "0/1 runs leave the task" in registered
