"""FMU diagrams that travel and FMU inputs left unwired.

``to_toml`` writes an FMU's path relative to the saved file, which is where
``load_diagram`` resolves it, so a saved diagram loads from any working directory and runs
the same, bit for bit. ``FMUBlock(..., unconnected="start")`` holds every unwired input at
the FMU's start value; by default an unwired input is refused, suggesting the option.
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings

import numpy as np
import pytest

pytest.importorskip("fmpy")

from fmu_models import BALL2, TANK3, build_fmu  # noqa: E402

from nnpid_cosim.blocks import Constant  # noqa: E402
from nnpid_cosim.blocks.fmu import FMUBlock  # noqa: E402
from nnpid_cosim.diagram import Diagram, DiagramError  # noqa: E402
from nnpid_cosim.files.diagram_file import load_diagram  # noqa: E402


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    if not sys.platform.startswith("linux") or shutil.which("gcc") is None:
        pytest.skip("the test FMUs are built with gcc on Linux")
    folder = tmp_path_factory.mktemp("fmus")
    return build_fmu(BALL2, folder / "ball"), build_fmu(TANK3, folder / "tank")


def _quiet(*args, **kwargs) -> FMUBlock:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the test models' String variables have no port
        return FMUBlock(*args, **kwargs)


def test_a_saved_fmu_diagram_loads_from_any_working_directory(models, tmp_path, monkeypatch):
    ball, _ = models
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ball, work / "Ball2.fmu")
    monkeypatch.chdir(work)
    d = Diagram()
    d.add("ball", _quiet("Ball2.fmu", unconnected="start"))  # relative to the cwd
    first = d.run(0.05)
    (work / "sub").mkdir()
    saved = d.to_toml("sub/x.toml", t_end=0.05)
    assert 'path = "../Ball2.fmu"' in saved.read_text()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loaded = load_diagram(work / "sub" / "x.toml")
        monkeypatch.chdir(tmp_path)  # and the working directory changes before the run
        again = loaded.run()
    assert again.signals == first.signals
    assert all(np.array_equal(again[s], first[s]) for s in first.signals)


def test_an_unwired_fmu_input_is_refused_with_the_option_named(models):
    _, tank = models
    d = Diagram()
    d.add("tank", _quiet(tank))
    d.add("u", Constant([1.0, 2.0, 3.0], unit="m"))
    d.connect("u.y", "tank.u")
    with pytest.raises(DiagramError) as info:
        d.check()
    assert str(info.value) == (
        "block 'tank' (FMUBlock): input port 'n_in' is not connected; FMUBlock(..., "
        "unconnected='start') (unconnected = \"start\" in a diagram file) holds every unwired "
        "input at the FMU's start value"
    )
    with pytest.raises(ValueError, match="unconnected must be one of 'error', 'start', got 'zero'"):
        _quiet(tank, unconnected="zero")


def test_unconnected_start_holds_the_start_values(models, tmp_path):
    _, tank = models
    held = _quiet(tank, unconnected="start")
    assert {k: v.tolist() for k, v in held.start_inputs.items()} == {"u": [0.0, 0.0, 0.0],
                                                                     "n_in": [0.0]}  # fmt: skip
    d = Diagram()
    d.add("tank", held)
    d.add("u", Constant([1.0, 2.0, 3.0], unit="m"))
    d.connect("u.y", "tank.u")
    wired = Diagram()
    wired.add("tank", _quiet(tank))
    wired.add("u", Constant([1.0, 2.0, 3.0], unit="m"))
    wired.add("n", Constant(0.0))
    wired.connect("u.y", "tank.u")
    wired.connect("n.y", "tank.n_in")
    a, b = d.run(0.05), wired.run(0.05)
    assert np.array_equal(a["tank.x"], b["tank.x"]) and np.ptp(a["tank.x"]) > 0
    given = _quiet(tank, {"u": [0.5, 0.5, 0.5]}, unconnected="start")
    assert given.start_inputs["u"].tolist() == [0.5, 0.5, 0.5]
    d.to_toml(tmp_path / "t.toml", t_end=0.05)
    assert 'unconnected = "start"' in (tmp_path / "t.toml").read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loaded = load_diagram(tmp_path / "t.toml")
        again = loaded.run()
    assert np.array_equal(again["tank.x"], a["tank.x"])
    assert os.path.isabs(str(loaded.diagram.blocks["tank"].path))
