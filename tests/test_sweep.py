"""Tests of the sweep: spec parsing and errors, expansion, the store and resume.

Runs are short (0.2 s of simulated time, ~0.05 s of wall time each). The engines are in
test_sweep_engines.py, the summary and the command's output in test_sweep_outputs.py. The
fixtures ``reference`` (the small sweep, run once per session) and ``sweep_command`` are in
conftest.py, the small sweep's spec and the bit-for-bit comparison in sweep_helpers.py.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_helpers import SMALL, _assert_bit_identical, _spec, _table

from nnpid_cosim.analysis.registry import METRICS
from nnpid_cosim.experiments.sweep import (
    ResultStore,
    SpecError,
    SweepError,
    expand,
    loads_spec,
    run_sweep,
)

pq = pytest.importorskip("pyarrow.parquet")
_METRIC_NAMES = tuple(METRICS)


# --------------------------------------------------------------------------------------------
# the spec
# --------------------------------------------------------------------------------------------


def test_spec_parsing():
    spec = _spec(
        """\
        name = "all"
        description = "every table"
        controllers = ["pid", "nnpid-ac"]
        scenarios = ["no-load", "disturbance"]
        seeds = { first = 100, count = 3 }

        [run]
        t_end = 1.5
        traces = true

        [fixed]
        noise_sigma_deg = 0.01
        nnpid-ac.rule = "ckf3"

        [grid]
        payload = [0, 1.0]

        [grid.nnpid-ac]
        kappa = [10.0, 25.0]

        [random]
        samples = 4
        seed = 9
        disturbance_start = { uniform = [0.5, 1.0] }
        nnpid-ac.time_update = { choice = ["cholesky", "tria"] }

        [summary]
        metrics = ["overshoot_pct"]
        joints = [3, 2]
        """
    )
    assert spec.name == "all" and spec.description == "every table"
    assert spec.controllers == ("pid", "nnpid-ac")
    assert spec.seeds == (100, 101, 102)
    assert spec.t_end == 1.5 and spec.plant == "analytical" and spec.traces
    assert spec.fixed == {"noise_sigma_deg": 0.01, "nnpid-ac.rule": "ckf3"}
    assert spec.grid == {"payload": (0.0, 1.0), "nnpid-ac.kappa": (10.0, 25.0)}
    assert isinstance(spec.grid["payload"][0], float)
    assert spec.random == {
        "disturbance_start": ("uniform", (0.5, 1.0)),
        "nnpid-ac.time_update": ("choice", ("cholesky", "tria")),
    }
    assert spec.samples == 4 and spec.random_seed == 9
    assert spec.swept == ("payload", "nnpid-ac.kappa", "disturbance_start", "nnpid-ac.time_update")
    assert spec.figure_metrics == ("overshoot_pct",) and spec.joints == (2, 3)
    assert spec.variable_label("payload") == "payload (kg)"
    assert spec.is_numeric("nnpid-ac.kappa") and not spec.is_numeric("nnpid-ac.time_update")


BASE = 'controllers = ["pid", "nnpid-ac"]\nscenarios = ["no-load"]\nseeds = [1, 2]\n'

SPEC_ERRORS = [
    # (text, line, words in the message)
    (BASE + "colour = 1\n", 4, ["unknown key 'colour'", "accepted: name, description"]),
    ('controllers = ["pid", "nope"]\nscenarios = ["no-load"]\nseeds = [1]\n', 1,
     ["unknown controller 'nope'", "nnpid-ac"]),
    ('controllers = ["pid"]\nscenarios = ["x"]\nseeds = [1]\n', 2,
     ["unknown scenario 'x'", "max-load"]),
    ('controllers = ["pid"]\nscenarios = ["no-load"]\n', None, ["`seeds` is required"]),
    ('controllers = ["pid"]\nscenarios = ["no-load"]\nseeds = [1, -2]\n', 3, ["integers >= 0"]),
    (BASE + "[run]\nt_end = 1\nstep = 2\n", 6, ["unknown key 'step' in [run]", "t_end, plant"]),
    (BASE + '[run]\nplant = "hw"\n', 5, ["unknown plant 'hw'", "analytical, fmu"]),
    (BASE + "[run]\nt_end = -1\n", 5, ["t_end must be a number > 0"]),
    (BASE + "\n[grid]\npayload = [1.0]\nmass = [1.0]\n", 7,
     ["unknown variable 'mass' in [grid]", "payload, disturbance_amplitude", "noise_sigma_deg"]),
    (BASE + "\n[grid]\npayload = 1.0\n", 6, ["non-empty list", "[fixed]"]),
    (BASE + "\n[grid]\npayload = [1.0, -1.0]\n", 6,
     ["payload = -1 kg is outside the plant's accepted range [0, 50] kg"]),
    (BASE + "\n[fixed]\npayload = 60\n", 6,
     ["payload = 60 kg is outside the plant's accepted range [0, 50] kg", "point mass"]),
    (BASE + "\n[random]\nsamples = 2\npayload = { uniform = [1, 60] }\n", 7,
     ["payload = 60 kg is outside the plant's accepted range [0, 50] kg"]),
    (BASE + "\n[grid]\nnoise_sigma_deg = [-0.1]\n", 6, ["noise_sigma_deg must be >= 0 deg"]),
    (BASE + "\n[grid]\npayload = [1.0, 1]\n", 6, ["lists a value twice"]),
    (BASE + "\n[grid]\nnnpid-ac.qq = [1.0]\n", 6,
     ["unknown setting 'qq' of controller 'nnpid-ac'", "kappa", "rule"]),
    (BASE + "\n[grid.nnpid-ac]\nkappa = [1.0]\nfoo = [2]\n", 7, ["unknown setting 'foo'"]),
    (BASE + '\n[grid]\nnnpid-ac.rule = ["jia5", "bogus"]\n', 6,
     ["nnpid-ac.rule = 'bogus' is not accepted", "'ckf3', 'jia5', 'stroud53'"]),
    (BASE + "\n[grid]\nnnpid.eta_out = [1.0]\n", 6, ["'nnpid' is not among the controllers"]),
    (BASE + "\n[fixed]\nnnpid-ac.seed = 3\n", 6, ["cannot be set", "`seeds`"]),
    (BASE + "\n[random]\nsamples = 3\npayload = { gauss = [0, 1] }\n", 7,
     ["one distribution", "uniform", "loguniform", "choice"]),
    (BASE + "\n[random]\npayload = { uniform = [0, 1] }\n", 5, ["needs `samples`"]),
    (BASE + "\n[random]\nsamples = 2\nnnpid-ac.q = { loguniform = [0, 1] }\n", 7,
     ["loguniform needs 0 < low"]),
    (BASE + "\n[random]\nsamples = 2\npayload = { uniform = [1, 0] }\n", 7, ["low <= high"]),
    (BASE + "\n[fixed]\npayload = 1.0\n[grid]\npayload = [1.0, 2.0]\n", 8,
     ["in both [fixed] and [grid]"]),
    (BASE + "[run]\nt_end = 1.0\n[grid]\ndisturbance_start = [0.5, 1.5]\n", 7,
     ["disturbance_start 1.5 s is not before t_end 1.0 s"]),
    (BASE + "[grid\n", 4, ["TOML syntax error"]),
    (BASE + '[summary]\nmetrics = ["overshoot"]\n', 5,
     ["unknown metric 'overshoot'", "overshoot_pct"]),
    (BASE + "[summary]\njoints = [0, 2]\n", 5, ["joints must be"]),
]  # fmt: skip


@pytest.mark.parametrize(("text", "line", "words"), SPEC_ERRORS)
def test_spec_errors_name_the_line_and_what_is_accepted(text, line, words):
    with pytest.raises(SpecError) as info:
        loads_spec(text, source="s.toml")
    message = str(info.value)
    assert message.startswith(f"s.toml:{line}: " if line else "s.toml: "), message
    for word in words:
        assert word in message, message


def test_fmu_path_must_exist(tmp_path):
    with pytest.raises(SpecError, match="no FMU at"):
        loads_spec(BASE + '[run]\nplant = "fmu"\nfmu = "missing.fmu"\n', base_dir=tmp_path)
    with pytest.raises(SpecError, match='plant is not "fmu"'):
        loads_spec(BASE + '[run]\nfmu = "x.fmu"\n')


# --------------------------------------------------------------------------------------------
# expansion
# --------------------------------------------------------------------------------------------

EXPANSION = """\
controllers = ["pid", "nnpid-ac"]
scenarios = ["no-load", "max-load"]
seeds = [1, 2, 3]
[run]
t_end = 1.0
[grid]
payload = [0.0, 1.0, 2.0]
nnpid-ac.q = [1e-6, 1e-5]
[random]
samples = 2
seed = 5
disturbance_amplitude = { uniform = [-20.0, -5.0] }
nnpid-ac.kappa = { loguniform = [5.0, 50.0] }
"""


def test_grid_expansion_count_and_content():
    spec = _spec(EXPANSION)
    configs = expand(spec)
    # pid: 2 scenarios x 3 payloads x 2 draws x 3 seeds; nnpid-ac: also x 2 q
    assert spec.n_runs() == len(configs) == 36 + 72
    assert len({c.run_id for c in configs}) == len(configs)
    pid = [c for c in configs if c.controller == "pid"]
    ac = [c for c in configs if c.controller == "nnpid-ac"]
    assert len(pid) == 36 and all(c.controller_options == () for c in pid)
    assert {dict(c.controller_options)["q"] for c in ac} == {1e-6, 1e-5}
    assert {c.payload for c in configs} == {0.0, 1.0, 2.0}  # the grid replaces max-load's 2 kg
    # the random draws: in range, the same for every controller, scenario and seed
    amplitudes = {c.disturbance_amplitude for c in configs}
    assert len(amplitudes) == 2 and all(-20.0 <= a <= -5.0 for a in amplitudes)
    kappas = {dict(c.controller_options)["kappa"] for c in ac}
    assert len(kappas) == 2 and all(5.0 <= k <= 50.0 for k in kappas)
    # no-load had no disturbance: it gets the default pulse with the drawn amplitude
    assert {(c.disturbance_start, c.disturbance_duration) for c in configs} == {(2.0, 0.05)}
    # the nesting order: controllers, scenarios, grid, draws, seeds
    assert [c.seed for c in configs[:6]] == [1, 2, 3, 1, 2, 3]
    assert [c.controller for c in configs[:36]] == ["pid"] * 36


def test_random_draws_are_seeded_by_the_spec():
    a, b = expand(_spec(EXPANSION)), expand(_spec(EXPANSION))
    assert [c.run_id for c in a] == [c.run_id for c in b]
    other = expand(_spec(EXPANSION.replace("seed = 5", "seed = 6")))
    assert {c.disturbance_amplitude for c in other}.isdisjoint({c.disturbance_amplitude for c in a})
    # a variable's draws do not depend on the other random variables
    fewer = expand(_spec(EXPANSION.replace("nnpid-ac.kappa = { loguniform = [5.0, 50.0] }", "")))
    assert {c.disturbance_amplitude for c in fewer} == {c.disturbance_amplitude for c in a}


def test_run_id_is_the_configuration():
    spec = _spec(SMALL)
    configs = expand(spec)
    first = configs[0]
    # 16 hex digits of the SHA-256 of the canonical configuration, as documented
    assert re.fullmatch(r"[0-9a-f]{16}", first.run_id)
    assert first.run_id == hashlib.sha256(first.config_json().encode()).hexdigest()[:16]
    assert len({c.run_id for c in configs}) == len(configs)  # each differing run its own id
    # changing the spec's irrelevant parts does not change the ids of the same runs
    renamed = expand(_spec(SMALL.replace('name = "small"', 'name = "other"')))
    assert [c.run_id for c in renamed] == [c.run_id for c in configs]
    identity = json.loads(first.config_json())
    assert identity["seed"] == 1 and identity["t_end_s"] == 0.2 and identity["payload_kg"] == 0.0
    # identical configurations are one run: a choice of one value drawn 3 times
    merged = expand(_spec(BASE + "[random]\nsamples = 3\npayload = { choice = [1.0] }\n"))
    assert len(merged) == 2 * 2  # 2 controllers x 2 seeds


# --------------------------------------------------------------------------------------------
# the store and resume
# --------------------------------------------------------------------------------------------


def test_resume_after_interrupt_neither_duplicates_nor_loses(reference, tmp_path):
    _, expected = reference
    seen = []

    def interrupt(result):
        seen.append(result.config.run_id)
        if len(seen) == 5:
            raise KeyboardInterrupt  # as a second Ctrl-C: abandon

    progress = io.StringIO()
    first = run_sweep(_spec(), tmp_path, jobs=1, stream=progress, summary=False,
                      on_result=interrupt)  # fmt: skip
    assert first.interrupted and not first.complete and len(first.results) == 5
    stored = set(ResultStore(tmp_path).done_ids())
    assert stored == set(seen)  # every accepted run was flushed on the way out
    text = progress.getvalue()
    assert "runs/s" in text and "left" in text and "\r" not in text  # plain lines, no tty

    with pytest.raises(SweepError, match="--resume"):
        run_sweep(_spec(), tmp_path, jobs=1, progress=False, summary=False)

    second = run_sweep(_spec(), tmp_path, jobs=1, resume=True, progress=False, summary=False)
    assert second.skipped == 5 and len(second.results) == 7 and second.complete
    assert not {r.config.run_id for r in second.results} & stored
    got = _table(tmp_path)
    ids = got.column("run_id").to_pylist()
    assert len(ids) == 48 and all(ids.count(i) == 4 for i in set(ids))
    _assert_bit_identical(got, expected)
    third = run_sweep(_spec(), tmp_path, jobs=1, resume=True, progress=False, summary=False)
    assert third.skipped == 12 and not third.results


def test_first_ctrl_c_finishes_the_running_run(tmp_path):
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT has a custom handler here")

    def ctrl_c(result):
        if not hasattr(ctrl_c, "sent"):
            ctrl_c.sent = True
            os.kill(os.getpid(), signal.SIGINT)

    from nnpid_cosim.experiments.sweep.batches import plan_units

    stream = io.StringIO()
    result = run_sweep(_spec(), tmp_path, jobs=1, stream=stream, summary=False, on_result=ctrl_c)
    assert "finishing the run(s) in progress" in stream.getvalue()
    # the runs in progress are the first batch (the 2 seeds of the first setting): both kept
    first_batch = plan_units(expand(_spec()))[0]
    assert len(first_batch) == 2
    assert result.interrupted and [r.config for r in result.results] == list(first_batch)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    assert ResultStore(tmp_path).done_ids() == {r.config.run_id for r in result.results}


def _cli_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parents[1]), env.get("PYTHONPATH", "")])
    return env


def test_resume_after_the_master_is_killed(reference, tmp_path):
    """SIGKILL of the sweep process: no cleanup at all; resume completes every run once."""
    _, expected = reference
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SMALL)
    out = tmp_path / "out"
    code = (
        "import sys; from nnpid_cosim import cli; "
        "cli.COMMANDS['sweep'] = ('nnpid_cosim.commands.sweep', 'sweep'); "
        "sys.exit(cli.main(sys.argv[1:]))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "sweep", str(spec_path), "--out", str(out), "--jobs", "1",
         "--flush-seconds", "0.001", "--no-progress"],
        env=_cli_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((out / "results").glob("part-*.parquet"))) >= 3:
                break
            time.sleep(0.02)
    finally:
        proc.kill()
        proc.wait()
    done = ResultStore(out).done_ids()
    assert 3 <= len(done) < 12, "the sweep should have been killed part-way"
    result = run_sweep(_spec(), out, jobs=1, resume=True, progress=False, summary=False)
    assert result.complete and result.skipped == len(done)
    _assert_bit_identical(_table(out), expected)


def test_partial_and_unreadable_part_files(reference, tmp_path, capsys):
    out, _ = reference
    results = tmp_path / "results"
    results.mkdir()
    (results / "part-0.parquet.tmp").write_bytes(b"PAR1 half written")
    (results / "part-1.parquet").write_bytes(b"not parquet")  # e.g. a disk error
    good = sorted((out / "results").glob("part-*.parquet"))[0]
    (results / good.name).write_bytes(good.read_bytes())
    store = ResultStore(tmp_path)
    expected = set(pq.read_table(good)["run_id"].to_pylist())
    assert store.done_ids() == expected  # a reader skips what it cannot read, and says so
    assert "skipped the unreadable" in capsys.readouterr().err
    assert (results / "part-0.parquet.tmp").exists()  # a reader never deletes anything
    assert store.recover() == [results / "part-1.parquet.unreadable"]  # the sweep does
    assert not list(results.glob("*.tmp")) and store.done_ids() == expected
    assert capsys.readouterr().err == ""


def test_a_write_that_fails_part_way_leaves_no_part_file_and_resume_reruns_the_lost_runs(
    reference, monkeypatch, tmp_path
):
    """The store's atomic write: a Parquet writer that writes a few bytes, then raises."""
    _, expected = reference
    real_write = pq.write_table
    calls = []

    def write_then_fail(table, where, *args, **kwargs):
        calls.append(table.column("run_id")[0].as_py())
        if len(calls) <= 2:
            return real_write(table, where, *args, **kwargs)
        where.write(b"PAR1\x15\x04")  # the first bytes of a Parquet file, then the disk fails
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", write_then_fail)
    configs = expand(_spec())
    with pytest.raises(OSError, match="No space left on device"):
        run_sweep(_spec(), tmp_path, jobs=1, progress=False, summary=False, flush_seconds=0)
    results = tmp_path / "results"
    stored = calls[:2]  # one run per flush: runs 1 and 2 were written, run 3's write failed
    assert stored == [c.run_id for c in configs[:2]] and calls[2] == configs[2].run_id
    parts = sorted(results.glob("part-*.parquet"))
    assert len(parts) == 2  # no part file under its final name for the failed write
    assert {pq.read_table(p)["run_id"][0].as_py() for p in parts} == set(stored)
    leftovers = list(results.glob("*.tmp"))
    assert leftovers and all(p.read_bytes() == b"PAR1\x15\x04" for p in leftovers)
    assert ResultStore(tmp_path).done_ids() == set(stored)

    monkeypatch.setattr(pq, "write_table", real_write)
    second = run_sweep(_spec(), tmp_path, jobs=1, resume=True, progress=False, summary=False)
    assert not list(results.glob("*.tmp"))  # recovery removed the half-written file
    assert second.skipped == 2 and second.complete
    assert [r.config.run_id for r in second.results] == [c.run_id for c in configs[2:]]
    _assert_bit_identical(_table(tmp_path), expected)


def test_a_run_stored_twice_reads_back_once_with_its_latest_rows(tmp_path):
    from nnpid_cosim.experiments.sweep import RunResult

    config = expand(_spec())[0]

    def result(iae: float) -> RunResult:
        rows = [{"joint": j, **dict.fromkeys(_METRIC_NAMES, iae), "diverged": False}
                for j in range(1, 5)]  # fmt: skip
        return RunResult(config, "ok", rows)

    store = ResultStore(tmp_path)
    store.add(result(1.0))
    store.flush()
    store.add(result(2.0))  # run again (its trace was missing): a second part file
    store.flush()
    table = store.read_results()
    assert table.num_rows == 4 and set(table["iae_deg_s"].to_pylist()) == {2.0}
    assert [r["joint"] for r in store.rows_of([config.run_id])] == [1, 2, 3, 4]
    store.clear()
    assert store.read_results() is None and not store.has_data()


def test_failures_are_recorded_and_retried_on_resume(monkeypatch, tmp_path):
    import nnpid_cosim.experiments.scenario_batch as scenario_batch
    import nnpid_cosim.experiments.scenarios as scenarios

    original = scenarios.run_scenario
    original_batch = scenario_batch.run_scenario_batch

    def flaky(scenario, controller, **kwargs):
        if controller == "nnpid-ac" and kwargs["seed"] == 2:
            raise RuntimeError("solver exploded (test)")
        return original(scenario, controller, **kwargs)

    def flaky_batch(scenario, controller, seeds, **kwargs):
        if controller == "nnpid-ac" and 2 in seeds:  # the batch raises: its runs run alone
            raise RuntimeError("solver exploded (test)")
        return original_batch(scenario, controller, seeds, **kwargs)

    monkeypatch.setattr(scenarios, "run_scenario", flaky)
    monkeypatch.setattr(scenario_batch, "run_scenario_batch", flaky_batch)
    spec = _spec(SMALL)
    first = run_sweep(spec, tmp_path, jobs=1, progress=False)
    assert len(first.failures) == 4 and not first.complete
    failures = ResultStore(tmp_path).read_failures().to_pylist()
    assert len(failures) == 4
    assert all(f["error"] == "RuntimeError: solver exploded (test)" for f in failures)
    assert all("Traceback" in f["traceback"] and f["controller"] == "nnpid-ac" for f in failures)
    assert all(json.loads(f["config_json"])["seed"] == 2 for f in failures)
    assert ResultStore(tmp_path).done_ids().isdisjoint(f["run_id"] for f in failures)
    summary = (tmp_path / "summary.md").read_text()
    assert "4 failed" in summary and "solver exploded (test)" in summary

    monkeypatch.setattr(scenarios, "run_scenario", original)
    monkeypatch.setattr(scenario_batch, "run_scenario_batch", original_batch)
    second = run_sweep(spec, tmp_path, jobs=1, resume=True, progress=False, summary=False)
    assert len(second.results) == 4 and second.complete and not second.failures
    assert _table(tmp_path).num_rows == 48


def test_one_session_per_folder(tmp_path):
    """Another process holds the folder (the lock is re-entrant within one process)."""
    holder = (
        "import sys\nfrom nnpid_cosim.experiments.sweep.campaign import folder_lock\n"
        "with folder_lock(sys.argv[1]):\n    print('held', flush=True)\n    sys.stdin.read()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", holder, str(tmp_path)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(SweepError, match=f"in use by process {proc.pid} "):
            run_sweep(_spec(), tmp_path, jobs=1, progress=False)
    finally:
        proc.stdin.close()
        proc.wait(timeout=60)


# --------------------------------------------------------------------------------------------
# the command line: spec errors, the example specs
# --------------------------------------------------------------------------------------------


def test_cli_spec_error_is_a_usage_error(sweep_command, tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text(BASE + "[grid]\nmass = [1.0]\n")
    assert sweep_command(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{spec}:5: unknown variable 'mass'" in err and "accepted: payload" in err
    # a payload the plant refuses is refused when the spec is read, before any run
    spec.write_text(BASE + "[fixed]\npayload = 60\n")
    assert sweep_command(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{spec}:5: payload = 60 kg is outside the plant's accepted range [0, 50] kg" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).parents[1] / "examples").glob("sweep_*.toml")),
    ids=lambda p: p.name,
)
def test_example_specs_parse(path):
    from nnpid_cosim.experiments.sweep import load_spec

    spec = load_spec(path)
    configs = expand(spec)
    assert configs and len({c.run_id for c in configs}) == len(configs)
