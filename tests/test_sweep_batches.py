"""The campaign's batches: runs of one structure run as one ``run_scenario_batch`` in a worker,
and the stored results are those of the runs one by one, to the last bit.

Short horizons keep this fast; the speed is in benchmarks/bench_modes.py and bench_sweep.py.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from sweep_helpers import SMALL, _assert_bit_identical, _table

from nnpid_cosim.experiments import scenario_batch, scenarios
from nnpid_cosim.experiments.sweep import ResultStore, loads_spec, run_sweep
from nnpid_cosim.experiments.sweep.batches import batch_key, plan_units, run_unit
from nnpid_cosim.experiments.sweep.expand import make_config
from nnpid_cosim.experiments.sweep.worker import run_config

pq = pytest.importorskip("pyarrow.parquet")

#: 12 runs: 2 controllers x 2 scenarios (noise: the sensor's seed; a pulse) x 3 seeds
SPEC = """\
name = "batches"
controllers = ["pid", "nnpid-ac"]
scenarios = ["sensor-noise", "disturbance"]
seeds = [3, 1, 2]

[run]
t_end = 0.3

[fixed]
disturbance_start = 0.1
"""


def _spec():
    return loads_spec(textwrap.dedent(SPEC), source="spec.toml")


def _same_rows(a: list[dict], b: list[dict]) -> bool:
    """The same rows, floats compared as bit patterns (NaN equal to NaN)."""
    if len(a) != len(b) or any(x.keys() != y.keys() for x, y in zip(a, b, strict=True)):
        return False
    for x, y in zip(a, b, strict=True):
        for key, value in x.items():
            if isinstance(value, float):
                if np.float64(value).view(np.int64) != np.float64(y[key]).view(np.int64):
                    return False
            elif value != y[key]:
                return False
    return True


class _Spy:
    """Counts the calls of a function it replaces (and passes them on)."""

    def __init__(self, function):
        self.function, self.calls = function, []

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.function(*args, **kwargs)


@pytest.fixture
def spies(monkeypatch):
    batch = _Spy(scenario_batch.run_scenario_batch)
    single = _Spy(scenarios.run_scenario)
    monkeypatch.setattr(scenario_batch, "run_scenario_batch", batch)
    monkeypatch.setattr(scenarios, "run_scenario", single)
    return batch, single


def test_a_batched_sweep_stores_the_runs_one_by_one_bit_for_bit(tmp_path, spies):
    batch, single = spies
    one = run_sweep(_spec(), tmp_path / "one", jobs=1, batch_size=1, progress=False,
                    summary=False)  # fmt: skip
    assert one.complete and len(single.calls) == 12 and not batch.calls
    single.calls.clear()
    many = run_sweep(_spec(), tmp_path / "many", jobs=1, progress=False, summary=False)
    assert many.complete and not single.calls  # every run went through a batch
    # one batch per controller and scenario, its seeds in the spec's order
    assert [c[0][2] for c in batch.calls] == [[3, 1, 2]] * 4
    a, b = _table(tmp_path / "one"), _table(tmp_path / "many")
    assert a.num_rows == 12 * 4
    _assert_bit_identical(a, b)
    assert set(b.column("mode").to_pylist()) == {"accelerated"}  # what "auto" ran, not "auto"
    # the seeds mattered: the noisy runs of NNPID-AC differ between seeds
    iae = {
        (r["controller"], r["scenario"], r["seed"]): r["iae_deg_s"]
        for r in b.to_pylist()
        if r["joint"] == 2
    }
    assert len({iae[("nnpid-ac", "sensor-noise", s)] for s in (1, 2, 3)}) == 3


def test_a_pool_of_batches_gives_the_in_process_runs(reference, tmp_path):
    _, expected = reference  # SMALL in this process, its runs in batches of 2 seeds
    spec = loads_spec(textwrap.dedent(SMALL), source="spec.toml")
    result = run_sweep(spec, tmp_path, jobs=2, batch_size=1, progress=False, summary=False)
    assert result.complete and result.engine == "local pool (2 processes)"
    _assert_bit_identical(_table(tmp_path), expected)


def test_the_units_keep_the_order_and_cut_only_runs_of_one_structure(tmp_path):
    configs = [make_config("no-load", "pid", s, t_end=0.1) for s in (1, 2, 3, 4, 5)]
    configs.insert(2, make_config("no-load", "pid", 9, t_end=0.2))  # another structure
    configs.append(make_config("no-load", "pid", 6, t_end=0.1, mode="normal"))
    configs.append(make_config("no-load", "pid", 7, t_end=0.1, mode="normal"))
    units = plan_units(configs, batch_size=2, jobs=1)
    assert [[c.seed for c in u] for u in units] == [[1, 2], [9], [3, 4], [5], [6], [7]]
    assert [c for u in units for c in u] == configs  # every run once, in order
    # a lone structure is shared by the workers
    assert [len(u) for u in plan_units(configs[3:6], batch_size=32, jobs=2)] == [2, 1]
    assert batch_key(configs[-1]) is None  # normal mode: run on its own
    options = make_config("no-load", "nnpid-ac", 1, t_end=0.1, controller_options={"q": 1e-5})
    assert batch_key(options) != batch_key(make_config("no-load", "nnpid-ac", 1, t_end=0.1))
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match=f"batch_size must be an integer >= 1, got {bad!r}"):
            plan_units(configs, batch_size=bad)
    from nnpid_cosim.experiments.sweep import run_campaign

    with pytest.raises(ValueError, match="batch_size must be an integer >= 1, got 0"):
        run_campaign(configs, tmp_path / "never", batch_size=0, progress=False)
    assert not (tmp_path / "never").exists()  # refused before the folder is touched


def test_a_batch_that_raises_runs_its_runs_one_by_one(monkeypatch):
    def refuse(*args, **kwargs):
        raise RuntimeError("no batch today")

    monkeypatch.setattr(scenario_batch, "run_scenario_batch", refuse)
    unit = tuple(make_config("no-load", "pid", s, t_end=0.1) for s in (1, 2))
    results = run_unit(unit)
    assert [r.status for r in results] == ["ok", "ok"]
    for got, config in zip(results, unit, strict=True):
        want = run_config(config)
        assert got.config == config and _same_rows(got.rows, want.rows)


def test_a_diverging_run_of_a_batch_is_kept_as_diverged_with_its_own_error(monkeypatch, spies):
    from nnpid_cosim.diagram.watch import weight_check

    # the weight watch at |w| <= 3: at kappa 5000 seed 3 passes it within 0.3 s, seed 1 not
    monkeypatch.setattr(scenarios, "weight_check", lambda: weight_check(3.0))
    unit = tuple(
        make_config("no-load", "nnpid-ac", s, t_end=0.3, controller_options={"kappa": 5000.0})
        for s in (1, 3)
    )
    batched = run_unit(unit)
    assert len(spies[0].calls) == 1 and not spies[1].calls  # one batch, no single run
    assert [r.status for r in batched] == ["ok", "diverged"]
    assert "its weights diverged" in batched[1].error and "(limit |w| <= 3)" in batched[1].error
    for got, config in zip(batched, unit, strict=True):
        want = run_config(config)
        assert (got.status, got.error) == (want.status, want.error)
        assert _same_rows(got.rows, want.rows)


def test_the_session_record_says_which_mode_ran(tmp_path):
    import json

    run_sweep(_spec(), tmp_path, jobs=1, progress=False, summary=False)
    info = json.loads((tmp_path / "sweep.json").read_text())
    assert info["mode"] == "auto" and info["modes_run"] == ["accelerated"]
    assert info["batch_size"] == 32
    assert ResultStore(tmp_path).modes() == {"accelerated"}


def test_the_workers_write_each_runs_trace_as_the_run_alone_gives_it(tmp_path):
    from nnpid_cosim.experiments.sweep import run_campaign, trace_path
    from nnpid_cosim.traces import write_trace

    configs = [make_config("sensor-noise", "nnpid-ac", s, t_end=0.1) for s in (5, 6, 7, 8)]
    result = run_campaign(configs, tmp_path / "c", jobs=2, progress=False)
    assert result.complete and all(r.trace is None and r.trace_written for r in result.results)
    for config in configs:
        alone = run_config(config, with_trace=True)
        expected = write_trace(tmp_path / f"{config.seed}.csv", alone.trace).read_bytes()
        assert trace_path(tmp_path / "c", config).read_bytes() == expected
