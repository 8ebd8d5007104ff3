"""The everyday blocks: Mux, Demux, Selector and element wiring ``arm.q[2]``; the sources
Sine, Ramp, Chirp, RepeatingSequence and FromFile; SineReference and QuinticReference. All
registered for diagram files and ``to_toml``, exported, and runnable in accelerated mode."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import nnpid_cosim.blocks as blocks
from nnpid_cosim.blocks import (
    Chirp,
    Constant,
    Demux,
    FromFile,
    Gain,
    Mux,
    QuinticReference,
    Ramp,
    RepeatingSequence,
    Selector,
    Sine,
    SineReference,
)  # fmt: skip
from nnpid_cosim.diagram import Diagram, DiagramError
from nnpid_cosim.diagram.symbolic import symbolic_form
from nnpid_cosim.files.block_registry import default_registry
from nnpid_cosim.files.diagram_file import load_diagram

NEW = ["Mux", "Demux", "Selector", "Sine", "Ramp", "Chirp", "RepeatingSequence", "FromFile",
       "SineReference", "QuinticReference"]  # fmt: skip


def test_every_new_block_is_exported_registered_and_has_its_own_symbolic_step():
    for name in NEW:
        assert name in blocks.__all__ and name in default_registry, name
        cls = getattr(blocks, name)
        assert default_registry.get(name)[0] is cls
        if name not in ("SineReference", "QuinticReference"):  # those are tabulated sources
            assert "symbolic_step" in cls.__dict__, name


def test_routing_and_element_wiring():
    d = Diagram()
    d.add("c", Constant([1.0, 2.0, 3.0, 4.0], unit="rad"))
    d.add("g", Gain(2.0))
    d.add("sel", Selector([4, 1]))
    d.add("mux", Mux([1, 2]))
    d.add("dm", Demux([2, 1]))
    d.connect("c.y[3]", "g.u")
    d.connect("c.y", "sel.u")
    d.connect("g.y", "mux.u1")
    d.connect("sel.y", "mux.u2")
    d.connect("mux.y", "dm.u")
    r = d.run(0.002)
    assert r["g.y"][-1] == 6.0 and r.units["g.y"] == "rad"
    assert r["sel.y"][-1].tolist() == [4.0, 1.0]
    assert r["mux.y"][-1].tolist() == [6.0, 4.0, 1.0]
    assert r["dm.y1"][-1].tolist() == [6.0, 4.0] and r["dm.y2"][-1] == 1.0
    assert str(d.connections[0]) == "c.y[3] -> g.u"
    bad = Diagram()
    bad.add("c", Constant([1.0, 2.0]))
    bad.add("g", Gain(1.0))
    bad.connect("c.y[3]", "g.u")
    with pytest.raises(DiagramError, match=r"connection 'c.y\[3\] -> g.u': output 'c.y' has "
                       r"elements 1..2 \(1-based\), not 3"):  # fmt: skip
        bad.check()
    with pytest.raises(ValueError, match="Selector indices are 1-based"):
        Selector([0, 1])
    with pytest.raises(ValueError, match="Mux widths must be an int >= 1 or a list"):
        Mux("ab")


def test_sources_against_their_closed_forms():
    t = 0.37
    assert Sine(2.0, 3.0, 0.5, 1.0).outputs(t, None)["y"][0] == 1.0 + 2.0 * math.sin(
        2 * math.pi * 3.0 * t + 0.5
    )
    assert Ramp(2.0, start=0.1, initial=1.0).outputs(t, None)["y"][0] == 1.0 + 2.0 * (t - 0.1)
    assert Ramp(2.0, start=0.5).outputs(t, None)["y"][0] == 0.0
    chirp = Chirp(1.0, f0=1.0, f1=5.0, duration=2.0)
    # instantaneous frequency f0 + k tau: the phase's derivative, by central differences
    phase = lambda tau: 2 * math.pi * (1.0 * tau + 0.5 * 2.0 * tau * tau)  # noqa: E731
    assert chirp.outputs(t, None)["y"][0] == pytest.approx(math.sin(phase(t)), abs=1e-15)
    seq = RepeatingSequence([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, -1.0, 0.0])
    values = [seq.outputs(x, None)["y"][0] for x in (0.25, 1.0, 1.5, 2.25, 3.0)]
    assert values == [0.25, -1.0, -0.5, 0.25, -1.0]
    with pytest.raises(ValueError, match="times must start at 0, be nondecreasing"):
        RepeatingSequence([0.0, 2.0, 1.0], [0.0, 1.0, 2.0])


def _recorded(tmp_path):
    d = Diagram()
    d.add("s", Sine([1.0, 2.0], 2.0, unit="rad"))
    r = d.run(0.1)
    r.to_csv(tmp_path / "rec.csv")
    return r


def test_from_file_plays_back_a_result_csv_and_parquet(tmp_path):
    r = _recorded(tmp_path)
    block = FromFile(tmp_path / "rec.csv")
    assert {k: (p.width, p.unit) for k, p in block.output_ports.items()} == {"s_y": (2, "rad")}
    d = Diagram()
    d.add("f", block)
    assert np.array_equal(d.run(0.1)["f.s_y"], r["s.y"])  # at the file's own times: exact
    between = FromFile(tmp_path / "rec.csv", columns={"a": "s.y[2]"}).outputs(0.0105, None)["a"]
    lo, hi = r["s.y[2]"][10], r["s.y[2]"][11]
    assert between[0] == pytest.approx(lo + 0.5 * (hi - lo), rel=1e-12)
    zoh = FromFile(tmp_path / "rec.csv", columns={"a": ["s.y[2]"]}, interpolation="zoh")
    assert (
        zoh.outputs(0.0109, None)["a"][0] == lo
        and zoh.outputs(5.0, None)["a"][0] == r["s.y[2]"][-1]
    )
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    frame = pd.DataFrame({"time": r.time, "x": r["s.y[1]"]})
    frame.to_parquet(tmp_path / "rec.parquet")
    pq = FromFile(tmp_path / "rec.parquet", unit="rad")
    assert pq.outputs(0.05, None)["x"][0] == r["s.y[1]"][50]
    with pytest.raises(ValueError, match=r"port 'a': no column 'nope'; columns: time, s.y\[1\]"):
        FromFile(tmp_path / "rec.csv", columns={"a": "nope"})


def _all_sources(tmp_path) -> Diagram:
    d = Diagram()
    d.add("sine", Sine(1.0, 2.0, unit="rad"))
    d.add("ramp", Ramp(0.5, start=0.01, unit="rad"))
    d.add("chirp", Chirp(0.2, 1.0, 5.0, 0.1, unit="rad"))
    d.add("seq", RepeatingSequence([0.0, 0.01, 0.02], [0.0, 1.0, 0.0], unit="rad"))
    d.add("file", FromFile(tmp_path / "rec.csv"))
    d.add("sref", SineReference([0.1, 0.2], 0.05, 2.0))
    d.add("qref", QuinticReference(0.0, 1.0, duration=0.05))
    d.add("mux", Mux(6))
    for i, s in enumerate(("sine.y", "ramp.y", "chirp.y", "seq.y", "file.s_y[1]", "qref.y"), 1):
        d.connect(s, f"mux.u{i}")
    d.add("pick", Selector([2, 6]))
    d.connect("mux.y", "pick.u")
    d.add("split", Demux([1, 1]))
    d.connect("pick.y", "split.u")
    return d


def test_a_diagram_of_all_of_them_saves_loads_and_runs_accelerated(tmp_path):
    _recorded(tmp_path)
    d = _all_sources(tmp_path)
    normal = d.run(0.05)
    (tmp_path / "sub").mkdir()
    d.to_toml(tmp_path / "sub" / "all.toml", t_end=0.05)
    text = (tmp_path / "sub" / "all.toml").read_text()
    assert 'path = "../rec.csv"' in text and '"file.s_y[1] -> mux.u5"' in text
    again = load_diagram(tmp_path / "sub" / "all.toml").run()
    assert all(np.array_equal(again[s], normal[s]) for s in normal.signals)
    for block in d.flat()[0].values():
        symbolic_form(block, d.step)  # every one has a form
    if shutil.which("gcc") is None:
        pytest.skip("the accelerated mode needs a C compiler")
    fast = _all_sources(tmp_path).run(0.05, mode="accelerated")
    for s in normal.signals:
        np.testing.assert_allclose(fast[s], normal[s], rtol=0, atol=1e-14, err_msg=s)
