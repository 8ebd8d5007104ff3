"""Unit conversions checked: a Gain between two units of a known factor must carry it (to
1e-12 relative) or is refused naming it; ``UnitConversion`` needs no factor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain, UnitConversion
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.diagram.symbolic import has_symbolic_form
from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram, loads_diagram

K = math.pi / 180


def test_a_gain_with_the_inverse_factor_is_refused_naming_the_factor():
    with pytest.raises(ValueError) as info:
        Gain(180 / np.pi, input_unit="deg", output_unit="rad")
    assert str(info.value) == (
        f"Gain from 'deg' to 'rad' must carry the factor {K!r} (1 deg = 0.0174532925199 rad), "
        f"got k = {180 / np.pi!r}; write Gain({K!r}, input_unit='deg', output_unit='rad') or "
        "UnitConversion('deg', 'rad')"
    )


@pytest.mark.parametrize(
    ("k", "ok"),
    [(K, True), (K * (1 + 5e-13), True), (K * (1 + 5e-12), False), (0.0175, False),
     ([K, K], True), ([K, 2 * K], False), ([[K, 0.0], [0.0, K]], True), ([[0.0, K]], True)],
)  # fmt: skip
def test_the_factor_is_checked_to_1e_12_relative_elementwise(k, ok):
    if ok:
        Gain(k, input_unit="deg", output_unit="rad")
    else:
        with pytest.raises(ValueError, match="must carry the factor 0.017453292519943295"):
            Gain(k, input_unit="deg", output_unit="rad")


def test_gains_between_units_without_a_known_factor_are_free():
    Gain(20.0, input_unit="rad", output_unit="V")  # a controller gain
    Gain(3.0, input_unit="rad")  # one unit
    Gain(1e3, input_unit="s", output_unit="ms")
    with pytest.raises(ValueError, match="must carry the factor 1000.0"):
        Gain(1e-3, input_unit="s", output_unit="ms")


def test_unit_conversion_converts_and_is_a_file_type(tmp_path):
    d = Diagram()
    d.add("ref", Constant([90.0, -45.0], unit="deg"))
    d.add("conv", UnitConversion("deg", "rad"))
    d.add("dst", Gain(1.0, input_unit="rad"))
    d.connect("ref.y", "conv.u")
    d.connect("conv.y", "dst.u")
    r = d.run(0.001)
    assert np.array_equal(r["dst.y"][0], np.array([90.0, -45.0]) * K)
    assert r.units["conv.y"] == "rad" and has_symbolic_form(d.blocks["conv"])
    d.to_toml(tmp_path / "c.toml", t_end=0.001)
    assert 'type = "UnitConversion"' in (tmp_path / "c.toml").read_text()
    assert np.array_equal(load_diagram(tmp_path / "c.toml").run()["dst.y"], r["dst.y"])
    with pytest.raises(ValueError, match=r"no known factor from 'rad' to 'V'; known: deg -> rad"):
        UnitConversion("rad", "V")


def test_a_wrong_factor_in_a_diagram_file_is_refused_with_the_line():
    text = """connections = ["ref.y -> g.u"]
run = { t_end = 0.01 }
[blocks.ref]
type = "Constant"
value = 45.0
unit = "deg"
[blocks.g]
type = "Gain"
k = 57.29577951308232
input_unit = "deg"
output_unit = "rad"
"""
    with pytest.raises(
        DiagramFileError,
        match=r"f.toml:7: block 'g' \(Gain\): ValueError: Gain "
        r"from 'deg' to 'rad' must carry the factor 0.017453292519943295",
    ):
        loads_diagram(text, source="f.toml")
