"""reproduce over the tuned settings and replicates of a tuning record (a synthetic record
here: the registered settings and two others), and the old record read as one replicate."""

from __future__ import annotations

import csv
import json

import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.controllers import controller_settings
from nnpid_cosim.experiments.report_settings import pair_rows
from nnpid_cosim.experiments.settings_runs import evaluation_pairs
from nnpid_cosim.experiments.tuning.replicates import SCHEMA


def _record(path):
    registered = controller_settings("nnpid-ac")
    entry = lambda seed, settings: {"sampler_seed": seed, "settings": settings,  # noqa: E731
                                    "best_value": 1.0 + seed, "n_trials": 60}  # fmt: skip
    data = {
        "schema": SCHEMA,
        "settings": {
            "paper": {"nnpid-ac": [entry(0, {**registered, "kd_projection": False})]},
            "projected": {
                "nnpid-ac": [
                    entry(0, registered),
                    entry(1, {**registered, "kappa": 2.0 * registered["kappa"]}),
                ]
            },
        },  # fmt: skip
    }
    path.write_text(json.dumps(data))
    return path


def test_the_pairs_of_a_record(tmp_path):
    pairs = evaluation_pairs(["pid", "nnpid-ac", "nnpid-ac-stroud"], _record(tmp_path / "t.json"))
    assert [p.label for p in pairs] == ["paper-0", "projected-0", "projected-1"]
    assert pairs[1].from_main == {"nnpid-ac"}  # the registered settings
    assert pairs[0].from_main == set() and pairs[0].options["nnpid-ac"]["kd_projection"] is False
    # the Stroud-rule ablation is evaluated in the main campaign only, in no pair's runs...
    assert all("nnpid-ac-stroud" not in p.options for p in pairs)
    main_rows = [{"controller": c, "seed": 100} for c in ("pid", "nnpid-ac", "nnpid-ac-stroud")]
    tuned = {c for p in pairs for c in p.options}
    # ...nor in a pair's rows: the untuned baselines' and the pair's own
    own = [{"controller": "nnpid-ac", "seed": 100, "own": True}]
    assert pair_rows(main_rows, pairs[2], own, tuned) == [
        {"controller": "pid", "seed": 100},
        {"controller": "nnpid-ac", "seed": 100, "own": True},
    ]
    # the registered record, written before the settings: projected, replicate 0
    legacy = evaluation_pairs(["pid", "nnpid-ac"])
    if legacy[0].legacy:
        assert [p.label for p in legacy] == ["projected-0"]
        assert legacy[0].from_main == {"nnpid-ac"}


def test_reproduce_evaluates_every_setting_and_replicate(tmp_path):
    out = tmp_path / "out"
    argv = ["reproduce", "--seeds", "1", "--out", str(out), "--scenarios", "no-load",
            "--controllers", "pid,nnpid-ac", "--no-limit", "--jobs", "1",
            "--tuning-record", str(_record(tmp_path / "t.json"))]  # fmt: skip
    assert main(argv) == 0
    with (out / "comparisons.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["setting"], r["replicate"]) for r in rows} == {
        ("paper", "0"),
        ("projected", "0"),
        ("projected", "1"),
    }
    # a pair's own runs, in its folder; the registered pair's are the main campaign's
    assert (out / "settings" / "paper-0" / "metrics.csv").exists()
    assert (out / "settings" / "projected-1" / "metrics.csv").exists()
    assert not (out / "settings" / "projected-0").exists()
    verdicts = json.loads((out / "claims_settings.json").read_text())
    assert verdicts["no-load"]["projected: holds in"] in ("0 of 2", "1 of 2", "2 of 2")
    assert set(verdicts["no-load"]) >= {"paper-0", "projected-0", "projected-1"}
    claims = (out / "claims.md").read_text()
    assert "## Per setting and tuning replicate" in claims
    assert "setting `paper`, replicate 0" in claims  # its critic share, in words
    info = json.loads((out / "run.json").read_text())
    assert [p["setting"] + str(p["replicate"]) for p in info["settings_replicates"]] == [
        "paper0",
        "projected0",
        "projected1",
    ]


def test_quick_evaluates_the_first_replicate_of_each_setting(tmp_path):
    out = tmp_path / "out"
    argv = ["reproduce", "--quick", "--out", str(out), "--scenarios", "no-load",
            "--controllers", "pid,nnpid-ac", "--no-limit", "--jobs", "1",
            "--tuning-record", str(_record(tmp_path / "t.json"))]  # fmt: skip
    assert main(argv) == 0
    info = json.loads((out / "run.json").read_text())
    assert [p["setting"] + str(p["replicate"]) for p in info["settings_replicates"]] == [
        "paper0",
        "projected0",
    ]
    assert not (out / "settings" / "projected-1").exists()
    with (out / "comparisons.csv").open() as fh:
        pairs = {(r["setting"], r["replicate"]) for r in csv.DictReader(fh)}
    assert pairs == {("paper", "0"), ("projected", "0")}


def test_a_bad_tuning_record_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    status = main(["reproduce", "--quick", "--out", str(tmp_path / "o"),
                   "--tuning-record", str(bad)])  # fmt: skip
    assert status == 2
    err = capsys.readouterr().err
    assert "--tuning-record" in err and "not a readable tuning record" in err
    assert "has neither 'settings' nor 'controllers'" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("setting", ["moon"])
def test_an_unknown_setting_in_a_record_is_refused(tmp_path, setting, capsys):
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"settings": {setting: {}}}))
    status = main(["reproduce", "--quick", "--out", str(tmp_path / "o"),
                   "--tuning-record", str(path)])  # fmt: skip
    assert status == 2
    assert "unknown setting 'moon'; accepted: paper, projected" in capsys.readouterr().err


def test_the_registered_comparisons_keep_the_controllers_no_pair_holds(tmp_path):
    """projected-0 is the registered settings (a whole pair), but the Stroud ablation is in
    no pair: the registered comparisons are then the main campaign's own, with it."""
    out = tmp_path / "out"
    argv = ["reproduce", "--seeds", "1", "--out", str(out), "--scenarios", "no-load",
            "--controllers", "pid,nnpid-ac,nnpid-ac-stroud", "--no-limit", "--jobs", "2",
            "--tuning-record", str(_record(tmp_path / "t.json"))]  # fmt: skip
    assert main(argv) == 0
    with (out / "comparisons.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    baselines: dict[tuple[str, str], set[str]] = {}
    for r in rows:
        baselines.setdefault((r["setting"], r["replicate"]), set()).add(r["baseline"])
    assert baselines[("registered", "")] == {"pid", "nnpid-ac-stroud"}
    assert all("nnpid-ac-stroud" not in b for k, b in baselines.items() if k[0] != "registered")
    assert set(baselines) == {("registered", ""), ("paper", "0"), ("projected", "0"),
                              ("projected", "1")}  # fmt: skip
