"""The seed policy: one default seed for every random block, ``seed="random"`` drawn and
recorded, the seeds in every result, and a saved diagram that gives the same run."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Controller, MeasurementNoise
from nnpid_cosim.constants import DEFAULT_SEED, EVALUATION_SEEDS, TUNING_SEEDS
from nnpid_cosim.controllers import make_controller
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.files.diagram_file import load_diagram
from nnpid_cosim.seeds import resolve_seed


def _loop(controller) -> Diagram:
    d = Diagram()
    d.add("r", Constant([0.3, -0.2, 0.1, 0.4], unit="rad"))
    d.add("y", Constant([0.0, 0.1, 0.0, -0.1], unit="rad"))
    d.add("noise", MeasurementNoise(0.01, width=4, unit="rad"))
    d.add("ctl", controller)
    d.connect("r.y", "ctl.r")
    d.connect("y.y", "noise.u")
    d.connect("noise.y", "ctl.y")
    return d


def test_the_one_default_seed_is_used_everywhere():
    from nnpid_cosim.experiments.scenarios import build_diagram, run_scenario
    from nnpid_cosim.fmus.controller import DEFAULT_SEED as FMU_SEED
    from nnpid_cosim.fmus.controller import controller_recipe

    assert DEFAULT_SEED == 1000 and DEFAULT_SEED not in EVALUATION_SEEDS + TUNING_SEEDS
    assert FMU_SEED == DEFAULT_SEED
    for f in (run_scenario, build_diagram, controller_recipe):
        assert inspect.signature(f).parameters["seed"].default == DEFAULT_SEED, f.__name__
    w = Controller("nnpid-ac").state["w"]
    assert Controller("nnpid-ac").seed == DEFAULT_SEED
    assert np.array_equal(w, Controller("nnpid-ac", seed=DEFAULT_SEED).state["w"])
    assert np.array_equal(w, make_controller("nnpid-ac").state["w"])
    assert not np.array_equal(w, Controller("nnpid-ac", seed=DEFAULT_SEED + 1).state["w"])
    assert MeasurementNoise(0.1).seed == DEFAULT_SEED
    assert build_diagram("sensor-noise", "nnpid-ac").blocks["controller"].seed == DEFAULT_SEED


def test_an_unseeded_diagram_runs_the_same_twice_and_records_its_seeds():
    a = _loop(Controller("nnpid-ac")).run(0.02)
    b = _loop(Controller("nnpid-ac")).run(0.02)
    assert np.array_equal(a["ctl.u"], b["ctl.u"]) and np.ptp(a["ctl.u"]) > 0
    assert a.seeds == {"noise": DEFAULT_SEED, "ctl": DEFAULT_SEED}


def test_random_seed_is_drawn_recorded_and_saved(tmp_path):
    d = _loop(Controller("nnpid-ac", seed="random"))
    drawn = d.blocks["ctl"].seed
    assert isinstance(drawn, int) and 0 <= drawn < 2**32
    result = d.run(0.02)
    assert result.seeds["ctl"] == drawn
    result.to_csv(tmp_path / "run.csv")
    sidecar = json.loads((tmp_path / "run.json").read_text())
    assert sidecar["seeds"] == {"noise": DEFAULT_SEED, "ctl": drawn}
    assert sidecar["units"]["ctl.u[1]"] == "V" and sidecar["units"]["time"] == "s"
    d.to_toml(tmp_path / "d.toml", t_end=0.02)
    assert f"seed = {drawn}" in (tmp_path / "d.toml").read_text()
    again = load_diagram(tmp_path / "d.toml").run()
    assert again.seeds == result.seeds
    assert all(np.array_equal(again[s], result[s]) for s in result.signals)


def test_a_diagram_file_without_seed_gives_the_same_run(tmp_path):
    path = tmp_path / "f.toml"
    _loop(Controller("nnpid-ac")).to_toml(path, t_end=0.02)
    runs = [load_diagram(path).run() for _ in range(2)]
    assert np.array_equal(runs[0]["ctl.u"], runs[1]["ctl.u"])
    assert runs[0].seeds["ctl"] == DEFAULT_SEED


@pytest.mark.parametrize("bad", [-1, 1.5, True, "seven", [1]])
def test_a_bad_seed_is_refused_saying_what_is_accepted(bad):
    with pytest.raises(
        ValueError,
        match=r"seed must be an int >= 0, None \(the default seed 1000\)"
        r" or 'random'",
    ):
        resolve_seed(bad)
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        Controller("nnpid-ac", seed=bad)
