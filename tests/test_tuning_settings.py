"""The tuning record over settings and replicates: its schema, the old record read as the
projected setting, the registered default, and the tuning set."""

from __future__ import annotations

import json
import math

import pytest

from nnpid_cosim.constants import EVALUATION_SEEDS
from nnpid_cosim.experiments.tasks import ADAPTATION_TASKS, TUNING_TASKS
from nnpid_cosim.experiments.tuning import TUNING_JSON, tune
from nnpid_cosim.experiments.tuning.replicates import (
    SCHEMA,
    load_replicates,
    register_settings,
)
from nnpid_cosim.experiments.tuning.spaces import SETTINGS, setting_space


class _Synthetic:
    """A synthetic objective of the PID's gains whose optimum depends on the setting tag."""

    def __init__(self, offset: float) -> None:
        self.offset = offset

    def __call__(self, params):
        return self.offset + 1.0 / params["kp"] + abs(math.log(params["ki"])) * 1e-3, {"x": 0.0}


def _records(tmp_path):
    records = {}
    for setting in SETTINGS:
        for k in range(3):
            folder = tmp_path / setting / f"replicate-{k}"
            r = tune("pid-search", 3, folder, seed=k, evaluate=_Synthetic(0.1 * k),
                     space=setting_space("pid-search", setting))  # fmt: skip
            records.setdefault(setting, {}).setdefault("pid-search", []).append(r)
    return records


def test_the_record_holds_every_setting_and_replicate(tmp_path):
    path = register_settings(_records(tmp_path), wall_time_s=12.34, path=tmp_path / "t.json")
    data = json.loads(path.read_text())
    assert data["schema"] == SCHEMA and data["wall_time_s"] == 12.3
    for setting in ("paper", "projected"):
        reps = data["settings"][setting]["pid-search"]
        assert [r["sampler_seed"] for r in reps] == [0, 1, 2]
        for r in reps:
            assert {"sampler_seed", "trials", "best_value", "best_params", "space",
                    "bounds_hit"} <= set(r)  # fmt: skip
            assert len(r["trials"]) == r["n_trials"] == 3
            assert r["best_value"] == min(t["value"] for t in r["trials"])
            assert r["space"] == {"kp": [2.0, 200.0], "ki": [0.1, 1000.0], "kd": [0.005, 2.0]}
    # the registered default: the projected replicate with the lowest best value (seed 0 here)
    default = data["controllers"]["pid-search"]
    assert default["config"]["sampler_seed"] == 0
    loaded = load_replicates(path)
    assert set(loaded) == {"paper", "projected"}
    reps = loaded["paper"]["pid-search"]
    assert [r.replicate for r in reps] == [0, 1, 2] and not any(r.legacy for r in reps)
    assert reps[2].best_value == data["settings"]["paper"]["pid-search"][2]["best_value"]


def test_register_refuses_a_partial_run(tmp_path):
    records = _records(tmp_path)
    with pytest.raises(ValueError, match="needs every setting"):
        register_settings({"paper": records["paper"]}, wall_time_s=1.0, path=tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_the_old_record_reads_as_the_projected_setting_replicate_0(tmp_path):
    # a record written before the settings existed holds only "controllers" (the registered
    # record's "controllers" has that layout in both versions)
    current = json.loads(TUNING_JSON.read_text())
    old = {"written_by": "nnpid-cosim tune --register", "budgets": current["budgets"],
           "controllers": current["controllers"]}  # fmt: skip
    (tmp_path / "old.json").write_text(json.dumps(old))
    loaded = load_replicates(tmp_path / "old.json")
    assert list(loaded) == ["projected"]
    for name, reps in loaded["projected"].items():
        assert len(reps) == 1 and reps[0].legacy and reps[0].replicate == 0
        assert reps[0].settings == old["controllers"][name]["settings"]
        assert reps[0].sampler_seed == old["controllers"][name]["config"]["sampler_seed"]


def test_the_tuning_set_has_the_hard_cases_and_never_an_evaluated_task():
    assert {"max-load-tune", "disturbance-tune"} <= set(TUNING_TASKS)
    assert TUNING_TASKS["max-load-tune"].payload == 2.0
    assert TUNING_TASKS["disturbance-tune"].disturbance is not None
    assert not set(TUNING_TASKS) & set(ADAPTATION_TASKS)
    with pytest.raises(ValueError, match="evaluation seeds"):
        tune("pid-search", 1, "unused", seeds=[EVALUATION_SEEDS[0]])


def test_a_run_of_one_more_controller_merges_into_the_record(tmp_path):
    path = tmp_path / "t.json"
    register_settings(_records(tmp_path / "a"), wall_time_s=10.0, path=path)
    first = json.loads(path.read_text())
    extra = {}
    for setting in SETTINGS:
        for k in range(2):
            folder = tmp_path / "b" / setting / f"replicate-{k}"
            r = tune("pid-search", 2, folder, seed=10 + k, evaluate=_Synthetic(1.0),
                     space=setting_space("pid-search", setting))  # fmt: skip
            r = {**r, "controller": "pid-extra"}
            extra.setdefault(setting, {}).setdefault("pid-extra", []).append(r)
    register_settings(extra, wall_time_s=2.5, path=path, merge=True)
    data = json.loads(path.read_text())
    for setting in SETTINGS:  # the first run's entries are kept, the new controller added
        assert data["settings"][setting]["pid-search"] == first["settings"][setting]["pid-search"]
        assert [r["sampler_seed"] for r in data["settings"][setting]["pid-extra"]] == [10, 11]
    assert data["controllers"]["pid-search"] == first["controllers"]["pid-search"]
    assert data["controllers"]["pid-extra"]["controller"] == "pid-extra"
    assert [(r["controllers"], r["wall_time_s"]) for r in data["runs"]] == [
        (["pid-search"], 10.0), (["pid-extra"], 2.5)]  # fmt: skip
    assert data["wall_time_s"] == 12.5
    # without merge the file holds the one run
    register_settings(extra, wall_time_s=2.5, path=path)
    assert set(json.loads(path.read_text())["settings"]["paper"]) == {"pid-extra"}
