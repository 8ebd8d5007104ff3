"""Hostile diagram files: each one is refused before anything runs, with the file, the line
and what is wrong (and accepted); ``nnpid-cosim simulate`` turns them into exit status 2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain, Saturation, Step, Sum
from nnpid_cosim.cli import main
from nnpid_cosim.diagram import Diagram, DiagramError
from nnpid_cosim.files.diagram_file import DiagramFileError, loads_diagram

BASE = """description = "a step through a gain"
connections = ["ref.y -> g.u", "g.y -> out.u"]

[run]
step = 1e-3
t_end = 0.01

[blocks.ref]
type = "Step"
time = 0.005
unit = "rad"

[blocks.g]
type = "Gain"
k = 2.0
input_unit = "rad"

[blocks.out]
type = "UnitDelay"
unit = "rad"
"""


def line_of(text: str, snippet: str) -> int:
    """1-based number of the first line of ``text`` holding ``snippet``."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if snippet in line)


def load(text: str):
    """Load and check (as ``simulate`` does before running)."""
    loaded = loads_diagram(text, source="d.toml")
    loaded.diagram.check(loaded.t_end)
    return loaded


def file_error(text: str) -> str:
    with pytest.raises(DiagramFileError) as info:
        load(text)
    return str(info.value)


def diagram_error(text: str) -> str:
    with pytest.raises(DiagramError) as info:
        load(text)
    return str(info.value)


def test_the_base_file_is_sound():
    result = load(BASE).run()
    assert result["g.y"][-1] == 2.0


@pytest.mark.parametrize(
    ("old", "new", "what"),
    [
        ("k = 2.0", "k = 2.0 ]", "Expected newline or end of document after a statement"),
        ('type = "Gain"', 'type = "Gain', "Illegal character"),
        ("[blocks.out]", "[blocks.out", "Expected ']' at the end of a table declaration"),
        ("step = 1e-3", "step == 1e-3", "Invalid value"),
    ],
)
def test_toml_syntax_errors_give_the_line(old, new, what):
    text = BASE.replace(old, new)
    msg = file_error(text)
    assert msg.startswith(f"d.toml:{line_of(text, new)}: TOML syntax error: {what}")


def test_an_unknown_block_type_lists_the_types():
    msg = file_error(BASE.replace('"Gain"', '"Gian"'))
    assert msg.startswith("d.toml:14: block 'g': unknown block type 'Gian'; accepted types: ")
    for name in ("Gain", "ArmPlantBlock", "FMUBlock", "SensorDropout", "StuckActuator",
                 "PayloadChange", "Controller"):  # fmt: skip
        assert name in msg


def test_an_unknown_parameter_lists_the_accepted_ones():
    msg = file_error(BASE.replace("k = 2.0", "gain = 2.0"))
    assert msg == (
        "d.toml:15: unknown key 'gain' in block 'g' (Gain); accepted: k, width, input_unit, "
        "output_unit"
    )


def test_a_missing_parameter_is_named():
    msg = file_error(BASE.replace('type = "UnitDelay"\n', 'type = "MeasurementNoise"\n'))
    assert "d.toml:18: block 'out' (MeasurementNoise) needs sigma; accepted: sigma, seed" in msg


@pytest.mark.parametrize(
    ("old", "new", "where", "expected"),
    [
        ("time = 0.005", 'time = "5 ms"', "time =",
         "block 'ref' (Step): parameter 'time' must be a number, got '5 ms' (diagram files take "
         "plain numbers in SI units, without the unit: write time = 0.005)"),
        ("time = 0.005", "time = true", "time =",
         "block 'ref' (Step): parameter 'time' must be a number, got True (true and false are "
         "not numbers: write 1.0 or 0.0)"),
        ("time = 0.005", "time = [0.1, 0.2]", "time =",
         "block 'ref' (Step): parameter 'time' must be a number, got [0.1, 0.2]"),
        ('unit = "rad"\n\n[blocks.g]', "unit = 1\n\n[blocks.g]", "unit = 1",
         "block 'ref' (Step): parameter 'unit' must be a string, got 1"),
        # a value the factory itself refuses: its message, at the block's table
        ("k = 2.0", 'k = "fast"', 'k = "fast"',
         "block 'g' (Gain): parameter 'k' must be a list or a number, got 'fast'"),
    ],
)  # fmt: skip
def test_wrong_types_and_units_name_the_parameter(old, new, where, expected):
    text = BASE.replace(old, new)
    assert file_error(text) == f"d.toml:{line_of(text, where)}: {expected}"


def test_run_settings_with_units_or_bad_numbers_are_refused():
    assert file_error(BASE.replace("step = 1e-3", 'step = "1 ms"')) == (
        "d.toml:5: [run] step must be a finite number (s), got '1 ms'"
    )
    assert "[run] t_end must be a finite number (s), got inf" in file_error(
        BASE.replace("t_end = 0.01", "t_end = inf")
    )
    assert "step must be a finite number > 0 (s), got -0.001" in file_error(
        BASE.replace("step = 1e-3", "step = -1e-3")
    )


def test_plant_parameters_out_of_range_name_the_field_and_the_range():
    arm = BASE + '\n[blocks.arm]\ntype = "ArmPlantBlock"\npayload = -1.0\n'
    msg = file_error(arm)
    assert msg.startswith(f"d.toml:{line_of(arm, '[blocks.arm]')}: block 'arm' (ArmPlantBlock): ")
    assert "ArmParameters.payload = -1.0 kg is out of range; accepted: [0, 50] kg" in msg
    gear = arm.replace("payload = -1.0", "parameters = { gear_ratio = 0 }")
    assert "ArmParameters.gear_ratio = 0 1 is out of range; accepted: (0, inf)" in file_error(gear)
    typo = arm.replace("payload = -1.0", "parameters = { gear = 50 }")
    assert "unknown plant parameters ['gear']; accepted: supply_voltage" in file_error(typo)


def test_connections_to_unknown_blocks_and_ports_list_what_exists():
    msg = diagram_error(BASE.replace('"g.y -> out.u"', '"g.y -> out.x"'))
    assert "connection 'g.y -> out.x': block 'out' (UnitDelay) has no input port 'x' " in msg
    assert "(input ports: u)" in msg and "block 'out' (UnitDelay): input port 'u' is not " in msg
    msg = diagram_error(BASE.replace('"ref.y -> g.u"', '"reff.y -> g.u"'))
    assert "connection 'reff.y -> g.u': no block named 'reff' (blocks: ref, g, out)" in msg
    msg = file_error(BASE.replace('"ref.y -> g.u"', '"ref.y => g.u"'))
    assert "d.toml:2: connection 1 is 'ref.y => g.u'; write it as \"block.port -> block.port\"" in (
        msg
    )


def test_connections_with_mismatched_units_are_refused():
    msg = diagram_error(BASE.replace('input_unit = "rad"', 'input_unit = "V"\noutput_unit = "rad"'))
    assert msg == (
        "connection 'ref.y -> g.u': unit mismatch, output 'ref.y' is in rad but input 'g.u' "
        "expects V (convert with a Gain whose input_unit and output_unit say so)"
    )
    # spellings of one unit agree ("Nm" and "N.m" are read as N*m)
    spellings = (
        ("N m", "N.m"),
        ("Nm", "N*m"),
        ("N.m", "Nm"),
        ("m/s2", "m/s^2"),
        ("kg.m2", "kg m2"),
    )
    for a, b in spellings:
        d = Diagram()
        d.add("src", Constant(1.0, unit=a))
        d.add("g", Gain(1.0, input_unit=b))
        d.connect("src.y", "g.u")
        d.check()


def test_an_undeclared_unit_into_a_physical_input_is_refused_with_how_to_declare_it():
    # the trap: a reference in degrees, written without a unit, into a controller's r
    msg = diagram_error(BASE.replace('unit = "rad"\n\n[blocks.g]', "\n[blocks.g]"))
    assert msg == (
        "connection 'ref.y -> g.u': output 'ref.y' has no declared unit (\"1\") but input 'g.u' "
        'expects rad; declare the unit where the signal is made (unit="rad" on the source '
        'block, unit = "rad" in a diagram file), or convert it with a Gain if it is in another '
        "unit"
    )
    # the same through blocks that pass their input's unit on: the message names the source
    d = Diagram()
    d.add("ref", Step(0.1, final=45.0))
    d.add("err", Sum("+-"))
    d.add("sat", Saturation(-1.0, 1.0))
    d.add("q", Constant(0.0, unit="rad"))
    d.add("dst", Gain(1.0, input_unit="rad"))
    d.connect("ref.y", "err.u1")
    d.connect("q.y", "err.u2")
    d.connect("err.y", "sat.u")
    d.connect("sat.y", "dst.u")
    with pytest.raises(DiagramError) as info:
        d.check()
    assert info.value.problems == [
        "block 'err': its inputs carry different units (u1 in 1, u2 in rad); it passes one unit "
        'through, so declare the unit of an undeclared ("1") source, convert the odd one with a '
        "Gain, or declare the block's unit"
    ]
    chain = Diagram()
    chain.add("ref", Step(0.1, final=45.0))
    chain.add("sat", Saturation(-1.0, 1.0))
    chain.add("dst", Gain(1.0, input_unit="rad"))
    chain.connect("ref.y", "sat.u")
    chain.connect("sat.y", "dst.u")
    with pytest.raises(DiagramError, match="output 'sat.y' has no declared unit \\(\"1\", "
                       "passed on from 'ref.y'\\) but input 'dst.u' expects rad"):  # fmt: skip
        chain.check()
    # a dimensionless input still takes anything, and inherited units reach the result
    ok = Diagram()
    ok.add("ref", Step(0.0, final=1.0, unit="rad"))
    ok.add("sat", Saturation(-1.0, 1.0))
    ok.add("any", Gain(2.0, input_unit="1"))
    ok.connect("ref.y", "sat.u")
    ok.connect("sat.y", "any.u")
    assert ok.run(0.002).units["sat.y"] == "rad"


def test_a_deg_to_rad_connection_names_the_gain_that_converts_it():
    msg = diagram_error(BASE.replace('unit = "rad"\n\n[blocks.g]', 'unit = "deg"\n\n[blocks.g]'))
    k = math.pi / 180
    assert msg == (
        "connection 'ref.y -> g.u': unit mismatch, output 'ref.y' is in deg but input 'g.u' "
        f"expects rad (convert with UnitConversion('deg', 'rad') or Gain({k!r}, "
        "input_unit='deg', output_unit='rad'); in a diagram file: type = \"UnitConversion\", "
        'from_unit = "deg", to_unit = "rad")'
    )
    # and that Gain does it
    d = Diagram()
    d.add("ref", Constant([90.0, -45.0], unit="deg"))
    d.add("conv", Gain(k, input_unit="deg", output_unit="rad"))
    d.add("dst", Gain(1.0, input_unit="rad"))
    d.connect("ref.y", "conv.u")
    d.connect("conv.y", "dst.u")
    r = d.run(0.001)
    np.testing.assert_allclose(r["dst.y"][0], [math.pi / 2, -math.pi / 4], rtol=1e-15)
    assert r.units["dst.y"] == "rad"


def test_a_scalar_gain_infers_its_width_from_its_input():
    d = Diagram()
    d.add("g2", Gain(3.0))  # added before its driver: inference runs to a fixed point
    d.add("g1", Gain(2.0))
    d.add("c", Constant([1.0, 2.0, 3.0], unit="V"))
    d.connect("c.y", "g1.u")
    d.connect("g1.y", "g2.u")
    r = d.run(0.001)
    np.testing.assert_array_equal(r["g2.y"][0], [6.0, 12.0, 18.0])
    assert d.blocks["g2"].output_ports["y"].width == 3 and r.units["g2.y"] == "V"


def test_an_algebraic_loop_names_the_blocks_on_it():
    loop = """connections = ["a.y -> b.u", "b.y -> c.u1", "c.y -> a.u", "src.y -> c.u2"]
[run]
t_end = 0.01
[blocks.src]
type = "Constant"
[blocks.a]
type = "Gain"
[blocks.b]
type = "Gain"
[blocks.c]
type = "Sum"
"""
    msg = diagram_error(loop)
    assert msg.startswith("algebraic loop through blocks 'a' -> 'b' -> 'c' -> 'a'")
    assert "break the loop with a block without direct feedthrough" in msg


def test_end_times_and_sample_periods_that_are_not_whole_steps():
    msg = diagram_error(BASE.replace("t_end = 0.01", "t_end = 0.0105"))
    assert "t_end = 0.0105 s is not t0 + a whole number of steps of 0.001 s (nearest: 0.01 s " in (
        msg
    )
    ctl = BASE + '\n[blocks.c]\ntype = "Controller"\nname = "pid"\nts = 1.5e-3\n'
    msg = diagram_error(ctl)
    assert "block 'c' (PID): sample_period 0.0015 s is not an integer multiple of the step " in msg
    assert "(nearest: 0.001 s or 0.002 s)" in msg


def test_the_fault_blocks_are_registered_and_run_from_a_file():
    text = """connections = [
    "ref.y -> ctl.r", "meas.y -> ctl.y", "ctl.u -> stuck.u", "stuck.y -> arm.u",
    "tau.y -> arm.tau_d", "load.y -> arm.payload", "arm.q -> meas.u",
]
[run]
t_end = 0.05
[blocks.ref]
type = "Constant"
value = [0.8, -0.5, 1.0, 0.5]
unit = "rad"
[blocks.ctl]
type = "Controller"
name = "pid"
[blocks.stuck]
type = "StuckActuator"
start = 0.01
duration = 0.01
value = -5.0
width = 4
channels = [2]
[blocks.meas]
type = "SensorDropout"
start = 0.02
duration = inf
width = 4
unit = "rad"
[blocks.tau]
type = "Constant"
value = [0, 0, 0, 0]
unit = "N m"
[blocks.load]
type = "PayloadChange"
time = 0.03
payload = 2.0
[blocks.arm]
type = "ArmPlantBlock"
payload_input = true
"""
    result = load(text).run()
    t = result.time
    applied = result["stuck.y"]
    assert (applied[(t >= 0.01 - 1e-12) & (t < 0.02 - 1e-12), 1] == -5.0).all()
    frozen = result["meas.y"][t >= 0.02 - 1e-12]
    assert (frozen == frozen[0]).all()
    assert result["load.y"][-1] == 2.0


def test_simulate_turns_file_errors_into_exit_status_2_with_one_line(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(BASE.replace("time = 0.005", 'time = "5 ms"'))
    assert main(["simulate", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"nnpid-cosim simulate: error: {f}:10: block 'ref' (Step): parameter 'time' must be a "
        "number, got '5 ms' (diagram files take plain numbers in SI units, without the unit: "
        "write time = 0.005)"
    ]
    f.write_text(BASE.replace('"g.y -> out.u"', '"g.y -> out.x"'))
    assert main(["simulate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "nnpid-cosim simulate: error: " in err and "no input port 'x'" in err
    assert "Traceback" not in err
    assert main(["simulate", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read the diagram file: No such file or directory" in capsys.readouterr().err
