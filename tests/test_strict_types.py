"""Strict types at the edge: a string or a boolean where a number is expected is refused
with the key and the line; a NaN or Inf on any recorded signal, read or not, is reported
(a warning naming the signal and the time; ``simulate --strict`` exits 1)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from nnpid_cosim.blocks import Block, Constant, Gain, Port
from nnpid_cosim.cli import main
from nnpid_cosim.diagram import Diagram, NonFiniteOutputWarning
from nnpid_cosim.files.diagram_file import DiagramFileError, loads_diagram, register_block

FILE = """connections = ["s.y -> g.u"]
run = {{ t_end = 0.01 }}
[blocks.s]
type = "Step"
time = 0.0
final = {final}
[blocks.g]
type = "Gain"
k = {k}
"""


@pytest.mark.parametrize(
    ("final", "k", "message"),
    [
        ("1.0", '"20"', "f.toml:9: block 'g' (Gain): parameter 'k' must be a list or a number, "
         "got '20' (a number in quotes: write k = 20 without them)"),
        ("1.0", "true", "f.toml:9: block 'g' (Gain): parameter 'k' must be a list or a number, "
         "got True (true and false are not numbers: write 1.0 or 0.0)"),
        ("true", "2.0", "f.toml:6: block 's' (Step): parameter 'final' must be a list or a "
         "number, got True (true and false are not numbers: write 1.0 or 0.0)"),
        ("1.0", '[1.0, "2"]', "f.toml:9: block 'g' (Gain): parameter 'k' must be a number or a "
         "list of numbers, got [1.0, '2'] (the element '2' is a string: write numbers without "
         "quotes; true and false are not numbers)"),
        ("[0.0, false]", "2.0", "f.toml:6: block 's' (Step): parameter 'final' must be a number "
         "or a list of numbers, got [0.0, False] (the element False is true or false: write "
         "numbers without quotes; true and false are not numbers)"),
    ],
)  # fmt: skip
def test_strings_and_booleans_are_not_numbers(final, k, message):
    with pytest.raises(DiagramFileError) as info:
        loads_diagram(FILE.format(final=final, k=k), source="f.toml")
    assert str(info.value) == message


def test_numbers_still_load():
    d = loads_diagram(FILE.format(final="[1, 2.5]", k="2"), source="f.toml")
    assert np.array_equal(d.run()["g.y"][-1], [2.0, 5.0])


class LateNaN(Block):
    """A source that turns NaN from t = 4 ms on (an FMU output gone bad, read by nobody)."""

    def __init__(self) -> None:
        self.output_ports = {"y": Port(2, "1")}

    def outputs(self, t, inputs):
        return {"y": np.array([1.0, math.nan if t >= 0.004 else 0.0])}


def _diagram() -> Diagram:
    d = Diagram()
    d.add("bad", LateNaN())
    d.add("c", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("c.y", "g.u")
    return d


def test_an_unread_nan_is_reported_with_the_signal_and_the_time():
    with pytest.warns(NonFiniteOutputWarning) as seen:
        result = _diagram().run(0.01)
    assert result.non_finite() == {"bad.y": 0.004} and result.complete
    assert str(seen[0].message) == (
        "non-finite values (NaN or Inf) in the recorded signal 'bad.y' from t = 0.004 s; no "
        "block reads it, so the run went on (result.non_finite() lists them; simulate "
        "--strict exits 1)"
    )
    # rebuilt from its arguments (pickle; pytest-xdist's workers call cls(*args)): the same
    warning = seen[0].message
    for rebuilt in (type(warning)(*warning.args), pickle.loads(pickle.dumps(warning))):
        assert rebuilt.signals == {"bad.y": 0.004} and str(rebuilt) == str(warning)
    with pytest.warns(NonFiniteOutputWarning):  # recorded only when asked: not here
        _diagram().run(0.01, record=["bad.y"])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _diagram().run(0.01, record=["g.y"]).non_finite() == {}


def test_simulate_warns_and_exits_1_with_strict(tmp_path, capsys):
    register_block("LateNaN", LateNaN, replace=True)
    path = tmp_path / "nan.toml"
    path.write_text('connections = []\nrun = { t_end = 0.01 }\n[blocks.bad]\ntype = "LateNaN"\n')
    assert main(["simulate", str(path), "--out", str(tmp_path / "x.csv")]) == 0
    err = capsys.readouterr().err
    assert "nnpid-cosim simulate: warning: non-finite values (NaN or Inf) in the recorded " \
           "signal 'bad.y' from t = 0.004 s" in err  # fmt: skip
    assert main(["simulate", str(path), "--out", str(tmp_path / "x.csv"), "--strict"]) == 1
    assert (tmp_path / "x.csv").exists()
