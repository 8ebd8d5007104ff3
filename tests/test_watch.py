"""Every learner watched in every diagram: a diverging learning controller stops the run
with ``DivergenceError`` naming the block and the time, the partial trace kept, in Python
diagrams, subsystems and diagram files; ``simulate`` exits 1; ``watch=False`` turns it off."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Controller
from nnpid_cosim.cli import main
from nnpid_cosim.diagram import Diagram, DivergenceError, Subsystem
from nnpid_cosim.diagram.watch import WeightCheck, weight_check
from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram, loads_diagram

DIVERGING = {"nnpid-ac": {"p0": 1e300}, "nnpid": {"eta_out": 1e12}}


def _loop(controller, *, watch: bool = True) -> Diagram:
    d = Diagram()
    d.add("r", Constant([0.3, -0.2, 0.1, 0.4], unit="rad"))
    d.add("y", Constant([0.0, 0.1, 0.0, -0.1], unit="rad"))
    d.add("ctl", controller, watch=watch)
    d.connect("r.y", "ctl.r")
    d.connect("y.y", "ctl.y")
    return d


@pytest.mark.parametrize("name", sorted(DIVERGING))
def test_a_diverging_learner_stops_a_python_diagram(name):
    d = _loop(Controller(name, **DIVERGING[name]))
    with pytest.raises(DivergenceError) as info:
        d.run(0.5)
    err = info.value
    assert err.block == "ctl" and 0 < err.time < 0.01
    assert str(err).startswith(f"block 'ctl' ({type(d.blocks['ctl']).__name__}) diverged at t = ")
    assert "its weights diverged: weight" in str(err) and "(limit |w| <= 1e+06)" in str(err)
    assert not err.result.complete and 1 <= len(err.result.time) < 10
    assert np.all(np.isfinite(err.result["ctl.u"]))


def test_watch_false_turns_it_off_and_a_sound_learner_runs():
    d = _loop(Controller("nnpid", **DIVERGING["nnpid"]), watch=False)
    d.run(0.01)
    assert np.max(np.abs(d.blocks["ctl"].state["w"])) > 1e6  # it did diverge, unwatched
    assert len(_loop(Controller("nnpid-ac")).run(0.05).time) == 51
    with pytest.raises(TypeError, match=r"watch=\.\.\.\) must be True or False, got 'no'"):
        Diagram().add("x", Constant(1.0), watch="no")


def test_a_learner_in_a_subsystem_is_watched_and_a_given_check_is_not_doubled():
    inner = Diagram()
    inner.add("nn", Controller("nnpid-ac", **DIVERGING["nnpid-ac"]))
    outer = Diagram()
    outer.add("r", Constant([0.3] * 4, unit="rad"))
    outer.add("y", Constant([0.0] * 4, unit="rad"))
    outer.add("ctl", Subsystem(inner, inputs={"r": "nn.r", "y": "nn.y"}, outputs={"u": "nn.u"}))
    outer.connect("r.y", "ctl.r")
    outer.connect("y.y", "ctl.y")
    with pytest.raises(DivergenceError, match=r"block 'ctl\.nn' \(NNPIDAC\) diverged"):
        outer.run(0.1)
    d = _loop(Controller("nnpid-ac"))
    d.watch("ctl", weight_check(50.0))
    checks = d.flat()[2]["ctl"]
    assert len(checks) == 1 and isinstance(checks[0], WeightCheck) and checks[0].limit == 50.0


FILE = """connections = ["r.y -> ctl.r", "y.y -> ctl.y"]
[run]
t_end = 0.5
[blocks.r]
type = "Constant"
value = [0.3, -0.2, 0.1, 0.4]
unit = "rad"
[blocks.y]
type = "Constant"
value = [0.0, 0.1, 0.0, -0.1]
unit = "rad"
[blocks.ctl]
type = "Controller"
name = "nnpid-ac"
p0 = 1e300
"""


def test_a_diverging_learner_in_a_diagram_file_makes_simulate_exit_1(tmp_path, capsys):
    path = tmp_path / "f.toml"
    path.write_text(FILE)
    out = tmp_path / "run.csv"
    with pytest.raises(DivergenceError, match="block 'ctl' .* diverged at t = 0.001 s"):
        load_diagram(path).run()
    assert main(["simulate", str(path), "--out", str(out)]) == 1
    record = json.loads((tmp_path / "run.error.json").read_text())
    assert record["block"] == "ctl" and record["time_s"] == pytest.approx(0.001)
    assert len(np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)) == 1  # the partial trace
    capsys.readouterr()
    # watch = false turns it off, and to_toml keeps it
    path.write_text(FILE + "watch = false\n")
    loaded = load_diagram(path)
    loaded.diagram.to_toml(tmp_path / "again.toml", t_end=0.002)
    assert "watch = false" in (tmp_path / "again.toml").read_text()
    assert len(load_diagram(tmp_path / "again.toml").run().time) == 3
    with pytest.raises(
        DiagramFileError,
        match=r"f.toml:16: block 'ctl': watch must be true or "
        r"false \(false: do not stop a diverging learner\), got 'no'",
    ):
        loads_diagram(FILE + 'watch = "no"\n', source="f.toml")
