"""Diagram files (TOML): loading, the registry, every error message, and `simulate`."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain
from nnpid_cosim.cli import UsageError
from nnpid_cosim.commands import simulate
from nnpid_cosim.diagram import DiagramError, SimulationError
from nnpid_cosim.files.diagram_file import (
    BlockRegistry,
    DiagramFileError,
    default_registry,
    load_diagram,
    loads_diagram,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

MINIMAL = """\
connections = ["c.y -> g.u"]

[run]
step = 0.01
t_end = 0.1

[blocks.c]
type = "Constant"
value = 2.0

[blocks.g]
type = "Gain"
k = 3.0
"""


def error_of(text: str, **kwargs) -> str:
    with pytest.raises(DiagramFileError) as info:
        loads_diagram(text, source="d.toml", **kwargs)
    return str(info.value)


def test_the_example_file_runs_and_equals_the_python_example():
    loaded = load_diagram(EXAMPLES / "linear_closed_loop.toml")
    assert loaded.t_end == 1.0 and loaded.diagram.step == 1e-3
    assert loaded.block_types["joint"] == "LinearPlant"
    result = loaded.run()
    assert result.signals == ["ref.y", "joint.y", "kp.y", "drive.va"]  # [run] record
    spec = importlib.util.spec_from_file_location("example", EXAMPLES / "linear_closed_loop.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    reference = example.build().run(1.0)
    for name in result.signals:
        np.testing.assert_array_equal(result[name], reference[name])
    assert abs(result["joint.y"][-1] - 0.5) < 1e-4  # it settles on the reference


def test_a_minimal_file():
    loaded = loads_diagram(MINIMAL)
    r = loaded.run()
    np.testing.assert_array_equal(r["g.y"], np.full(11, 6.0))
    assert loaded.run(0.2).time[-1] == pytest.approx(0.2)


def test_toml_syntax_errors_report_the_line():
    text = MINIMAL.replace("t_end = 0.1", "t_end = = 0.1")
    assert error_of(text).startswith("d.toml:5: TOML syntax error: ")


def test_unknown_block_type_lists_the_accepted_types():
    text = MINIMAL.replace('type = "Gain"', 'type = "Gian"')
    msg = error_of(text)
    assert msg.startswith("d.toml:12: block 'g': unknown block type 'Gian'; accepted types: ")
    for name in ("Constant", "Drive", "FMUBlock", "Gain", "LinearPlant", "TorquePulse"):
        assert name in msg


def test_unknown_block_key_lists_the_accepted_keys():
    text = MINIMAL.replace("k = 3.0", "gain = 3.0")
    assert error_of(text) == (
        "d.toml:13: unknown key 'gain' in block 'g' (Gain); accepted: k, width, input_unit, "
        "output_unit"
    )


def test_unknown_top_level_and_run_keys_list_the_accepted_keys():
    msg = error_of("title = 'x'\n" + MINIMAL)
    assert msg == (
        "d.toml:1: unknown key 'title' in the top level; accepted: description, connections, "
        "run, blocks, layout, fmu"
    )
    msg = error_of(MINIMAL.replace("step = 0.01", "dt = 0.01"))
    assert msg == "d.toml:4: unknown key 'dt' in [run]; accepted: step, t_end, t0, record, mode"


def test_the_layout_table_is_ignored_by_the_loader():
    """``[layout]`` holds the studio's block positions; loading and running ignore it."""
    plain = loads_diagram(MINIMAL)
    laid_out = loads_diagram(MINIMAL + '\n[layout]\ng = [10.0, 20.0]\n"sub.x" = "anything"\n')
    assert list(laid_out.diagram.blocks) == list(plain.diagram.blocks)
    np.testing.assert_array_equal(laid_out.run()["g.y"], plain.run()["g.y"])


def test_missing_things_are_named():
    assert error_of(MINIMAL.replace("t_end = 0.1", "")) == (
        "d.toml:3: [run] needs t_end (the end time in s)"
    )
    msg = error_of(MINIMAL.replace('type = "Gain"\n', ""))
    assert msg.startswith("d.toml:11: block 'g' needs type = \"...\"; accepted types: ")
    text = MINIMAL + '\n[blocks.n]\ntype = "MeasurementNoise"\nseed = 3\n'
    assert error_of(text) == (
        "d.toml:15: block 'n' (MeasurementNoise) needs sigma; accepted: sigma, seed, width, "
        "mean, sample_period, unit"
    )  # the seed may be left out: the default seed (nnpid_cosim.constants.DEFAULT_SEED)


def test_bad_values_and_connections_are_reported_with_the_block():
    text = MINIMAL + '\n[blocks.s]\ntype = "Saturation"\nlower = 1.0\nupper = 0.0\n'
    assert error_of(text) == (
        "d.toml:15: block 's' (Saturation): ValueError: Saturation needs lower <= upper, got "
        "lower=1.0, upper=0.0"
    )
    text = MINIMAL.replace('"c.y -> g.u"', '"c.y => g.u"')
    assert error_of(text) == (
        "d.toml:1: connection 1 is 'c.y => g.u'; write it as \"block.port -> block.port\""
    )
    with pytest.raises(DiagramError, match="no block named 'x'"):
        loads_diagram(MINIMAL.replace('"c.y -> g.u"', '"c.y -> g.u", "x.y -> g.u"')).run()


def test_a_registry_takes_factories_lazy_names_and_providers():
    reg = BlockRegistry()
    reg.register("Const", Constant)
    reg.register("Twice", lambda width=1: Gain(2.0, width=width))
    reg.register("LazyGain", "nnpid_cosim.blocks.signal:Gain")
    reg.add_provider("no_such_module_for_blocks")
    text = """\
connections = ["c.y -> t.u", "t.y -> g.u"]
[run]
t_end = 0.002
[blocks.c]
type = "Const"
value = 1.5
[blocks.t]
type = "Twice"
[blocks.g]
type = "LazyGain"
k = -1.0
"""
    r = loads_diagram(text, registry=reg).run()
    np.testing.assert_array_equal(r["g.y"], [-3.0, -3.0, -3.0])
    msg = error_of(text.replace('"Const"', '"Step"'), registry=reg)
    assert "unknown block type 'Step'; accepted types: Const, LazyGain, Twice" in msg
    assert "(provider no_such_module_for_blocks failed to import: ModuleNotFoundError" in msg
    with pytest.raises(ValueError, match="already registered"):
        reg.register("Const", Gain)
    assert "Gain" in default_registry and "ArmPlantBlock" in default_registry.names()


def test_file_errors_are_file_errors(tmp_path):
    with pytest.raises(DiagramFileError, match="cannot read the diagram file"):
        load_diagram(tmp_path / "missing.toml")


# --------------------------------------------------------------------------- CLI


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    simulate.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_simulate_runs_a_file_and_writes_csv_and_plot(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    args = parse(str(EXAMPLES / "linear_closed_loop.toml"), "--out", str(out), "--plot", str(png))
    assert simulate.run(args) == 0
    text = capsys.readouterr().out
    assert "1000 steps of 0.001 s" in text and "joint.y = [0.49999" in text
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (1001, 5) and png.stat().st_size > 1000
    assert simulate.run(parse(str(EXAMPLES / "linear_closed_loop.toml"), "--t-end", "0.5")) == 0
    assert "500 steps" in capsys.readouterr().out


def test_simulate_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="give a diagram file"):
        simulate.run(parse())
    with pytest.raises(UsageError, match="either DIAGRAM.toml or --scenario"):
        simulate.run(parse("a.toml", "--scenario", "no-load"))
    with pytest.raises(UsageError, match="--controller, --seed need --scenario"):
        simulate.run(parse("a.toml", "--controller", "pid", "--seed", "3"))
    with pytest.raises(UsageError, match="--scenario needs --controller"):
        simulate.run(parse("--scenario", "no-load"))
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("k = 3.0", "kk = 3.0"))
    with pytest.raises(UsageError, match="bad.toml:13: unknown key 'kk'"):
        simulate.run(parse(str(bad)))
    bad.write_text(MINIMAL.replace("t_end = 0.1", "t_end = 0.105"))
    with pytest.raises(UsageError, match="not t0 \\+ a whole number of steps"):
        simulate.run(parse(str(bad)))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_simulate_writes_the_partial_result_when_a_run_fails(tmp_path):
    f = tmp_path / "nan.toml"
    f.write_text(
        'connections = ["z.y -> c.u", "c.y -> g.u"]\n[run]\nstep = 0.1\nt_end = 1.0\n'
        '[blocks.z]\ntype = "Constant"\n'
        '[blocks.c]\ntype = "LinearPlant"\nA = [[1.0e200]]\nB = [[0.0]]\nC = [[1.0]]\ndt = 0.1\n'
        'x0 = [1.0]\n[blocks.g]\ntype = "Gain"\n'
    )
    out = tmp_path / "partial.csv"
    with pytest.raises(SimulationError, match="non-finite value \\[inf\\] at input 'g.u'"):
        simulate.run(parse(str(f), "--out", str(out)))
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape[0] == 3 and np.isinf(table[-1, 2])  # time, z.y, c.y, ...


def test_simulate_scenario_mode_calls_run_scenario(monkeypatch, tmp_path, capsys):
    import nnpid_cosim.experiments.scenarios as scenarios

    calls = []

    class FakeRun:
        scenario, controller, plant, seed, wall_time, diverged = "no-load", "pid", "fmu", 3, 0.5, 0

        def to_csv(self, path):
            Path(path).write_text("t\n0\n")

    def fake(scenario, controller, **options):
        calls.append((scenario, controller, options))
        return FakeRun()

    monkeypatch.setattr(scenarios, "run_scenario", fake)
    out = tmp_path / "s.csv"
    args = parse("--scenario", "no-load", "--controller", "pid", "--plant", "fmu", "--seed", "3",
                 "--t-end", "1.5", "--out", str(out))  # fmt: skip
    assert simulate.run(args) == 0
    assert calls == [("no-load", "pid", {"plant": "fmu", "seed": 3, "t_end": 1.5})]
    assert out.read_text() == "t\n0\n"
    assert "scenario no-load, controller pid, plant fmu, seed 3" in capsys.readouterr().out


def test_the_arm_examples_load_and_the_fmu_one_equals_the_analytical_one():
    analytical = load_diagram(EXAMPLES / "arm_pid.toml")
    assert analytical.block_types == {
        "reference": "Constant",
        "ctl": "Controller",
        "arm": "ArmPlantBlock",
        "dist": "TorquePulse",
    }
    r = analytical.run(0.2)
    assert r["arm.q"].shape == (201, 4)
    from nnpid_cosim.fmus import ensure_fmu

    ensure_fmu()  # the example names the default build path; build it when missing or stale
    fmu = load_diagram(EXAMPLES / "arm_pid_fmu.toml").run(0.2)
    np.testing.assert_allclose(fmu["arm.q"], r["arm.q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fmu["ctl.u"], r["ctl.u"], rtol=0, atol=1e-9)


CONTROLLER = """\
connections = ["ref.y -> ctl.r", "q.y -> ctl.y"]
[run]
t_end = 0.002
[blocks.ref]
type = "Constant"
value = [0.1, 0.2, 0.3, 0.4]
unit = "rad"
[blocks.q]
type = "Constant"
value = [0.0, 0.0, 0.0, 0.0]
unit = "rad"
[blocks.ctl]
type = "Controller"
name = "nnpid-ac"
seed = 3
"""


def test_a_controller_is_named_one_way_with_its_registered_settings_and_checked_overrides():
    from nnpid_cosim.controllers import LEARNING_SETTINGS, NNPIDAC

    stored = LEARNING_SETTINGS["nnpid-ac"]
    ctl = loads_diagram(CONTROLLER).diagram.blocks["ctl"]
    assert type(ctl) is NNPIDAC and ctl.seed == 3
    assert ctl.kappa == stored["kappa"] != NNPIDAC().kappa  # the registered, not the default
    tuned = loads_diagram(CONTROLLER + "kappa = 7.5\n").diagram.blocks["ctl"]
    assert tuned.kappa == 7.5 and tuned.q == stored["q"]
    # a misspelt setting: the file's line, and every accepted key
    msg = error_of(CONTROLLER + "kapa = 7.5\n")
    assert msg.startswith(
        "d.toml:16: unknown key 'kapa' in block 'ctl' (Controller); accepted: name, seed, rule, "
        "guard_eps, p0, q, time_update, r0, r_min, r_fading, kappa, gamma, horizon, "
    )
    assert "kd_projection" in msg and "ts" in msg and "u_max" in msg
    msg = error_of(CONTROLLER.replace('"nnpid-ac"', '"nnpid-acc"'))
    assert msg == (
        "d.toml:14: block 'ctl' (Controller): unknown controller 'nnpid-acc'; accepted: 'pid', "
        "'pid-tuned', 'nnpid', 'ckf-nnpid', 'nnpid-ac', 'nnpid-ac-stroud', 'pid-search', "
        "'computed-torque', 'lqr-i', 'nmpc'"
    )
    # the class name alone would silently take the class defaults: refused, saying how
    msg = error_of(CONTROLLER.replace('type = "Controller"\nname = "nnpid-ac"', 'type = "NNPIDAC"'))
    assert msg == (
        "d.toml:13: block 'ctl': block type 'NNPIDAC' is not a diagram-file type: write type = "
        '"Controller" with name = "nnpid-ac" or "nnpid-ac-stroud" (the registered settings; the '
        "class alone would silently take its defaults), and override single settings by key "
        "(kappa = 10.0)"
    )


def test_the_controller_block_refuses_an_unknown_setting_in_python_too():
    from nnpid_cosim.blocks.controller import Controller

    with pytest.raises(ValueError, match=r"Controller 'pid' \(PID\): unknown setting 'kpp'; "
                       r"accepted: name, seed, kp, ki, kd, "):  # fmt: skip
        Controller("pid", kpp=3.0)
    assert Controller("pid", kp=3.0).effective_gains[:, 0].tolist() == [3.0] * 4
