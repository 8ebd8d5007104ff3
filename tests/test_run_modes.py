"""The run modes where users run things: ``run_scenario(mode=)``, ``simulate --mode``, the
diagram file's ``[run] mode``, the public limit of ``weight_check``, and the compiled-library
cache that parallel workers share (atomic write, one compile per library). No timing here:
see benchmarks/bench_sweep.py."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.diagram import AccelerationError, accelerate
from nnpid_cosim.diagram.accelerate import last_build
from nnpid_cosim.diagram.watch import vectorised_form
from nnpid_cosim.experiments.scenarios import WeightCheck, run_scenario, weight_check
from nnpid_cosim.files.diagram_file import DiagramFileError, loads_diagram
from nnpid_cosim.files.diagram_toml import diagram_to_toml

EXAMPLES = Path(__file__).parents[1] / "examples"

#: an LTI loop whose blocks all have a symbolic form (a small C loop, compiled in seconds)
LTI = """\
description = "P control of a first-order lag"
connections = ["ref.y -> err.u1", "lag.y -> err.u2", "err.y -> kp.u", "kp.y -> lag.u"]

[run]
step = 1e-3
t_end = 0.2
{mode}

[blocks.ref]
type = "Step"
time = 0.01
final = 1.0

[blocks.err]
type = "Sum"
signs = "+-"

[blocks.kp]
type = "Gain"
k = 5.0

[blocks.lag]
type = "LinearPlant"
num = [1.0]
den = [0.05, 1.0]
"""


# -- run_scenario ---------------------------------------------------------------------------


@pytest.mark.parametrize(("scenario", "controller"), [("disturbance", "pid"),
                                                      ("no-load", "nnpid-ac")])  # fmt: skip
def test_run_scenario_gives_the_same_traces_in_both_modes(scenario, controller):
    normal = run_scenario(scenario, controller, t_end=2.5, mode="normal")
    accelerate._LAST.clear()
    fast = run_scenario(scenario, controller, t_end=2.5, mode="accelerated")
    assert last_build()["library"]  # the accelerated loop really ran
    for name in ("time", "r", "q", "y", "u", "tau_d"):
        a, b = getattr(normal, name), getattr(fast, name)
        assert a.shape == b.shape and np.array_equal(a, b), name  # every bit
    assert not fast.diverged and not fast.failed
    if controller == "nnpid-ac":  # the controllers hold the same final weights
        w_normal = normal.controller_block.state["w"]
        assert np.array_equal(w_normal, fast.controller_block.state["w"])


def test_run_scenario_refuses_an_unknown_mode_and_the_fmu_in_accelerated_mode():
    with pytest.raises(
        ValueError, match=r"^unknown run mode 'fast'; accepted: auto, normal, accelerated$"
    ):
        run_scenario("no-load", "pid", t_end=0.01, mode="fast")
    # refused before the FMU is built or anything runs, naming the block
    with pytest.raises(AccelerationError, match=r"'plant' \(FMUBlock"):
        run_scenario("no-load", "pid", plant="fmu", t_end=0.01, mode="accelerated")


# -- simulate --mode ------------------------------------------------------------------------


def test_simulate_scenario_accelerated_writes_the_same_csv(tmp_path, capsys):
    paths = {}
    for mode in ("normal", "accelerated"):
        paths[mode] = tmp_path / f"{mode}.csv"
        argv = ["simulate", "--scenario", "disturbance", "--controller", "pid", "--t-end",
                "2.2", "--out", str(paths[mode]), "--mode", mode]  # fmt: skip
        assert main(argv) == 0
    assert "accelerated mode" in capsys.readouterr().out
    assert paths["normal"].read_bytes() == paths["accelerated"].read_bytes()


def test_simulate_diagram_file_accelerated_writes_the_same_csv(tmp_path, capsys):
    paths = {}
    for mode in ("normal", "accelerated"):
        paths[mode] = tmp_path / f"{mode}.csv"
        argv = ["simulate", str(EXAMPLES / "arm_pid.toml"), "--t-end", "2.2", "--out",
                str(paths[mode]), "--mode", mode]  # fmt: skip
        assert main(argv) == 0
    printed = capsys.readouterr().out
    assert printed.count("accelerated mode") == 1  # the normal run says nothing of it
    assert paths["normal"].read_bytes() == paths["accelerated"].read_bytes()


def test_simulate_accelerated_refuses_a_block_without_symbolic_form(tmp_path, capsys):
    out = tmp_path / "run.csv"
    argv = ["simulate", str(EXAMPLES / "linear_closed_loop.toml"), "--mode", "accelerated",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "nnpid-cosim simulate: error:" in err
    assert "'drive' (Drive)" in err and "mode='normal'" in err
    assert not out.exists()  # nothing was run
    # the scenario path too: the FMU plant
    argv = ["simulate", "--scenario", "no-load", "--controller", "pid", "--plant", "fmu",
            "--mode", "accelerated"]  # fmt: skip
    assert main(argv) == 2
    assert "'plant' (FMUBlock" in capsys.readouterr().err


def test_simulate_refuses_an_unknown_mode(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["simulate", str(EXAMPLES / "arm_pid.toml"), "--mode", "fast"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--mode" in err and "'normal'" in err and "'accelerated'" in err


# -- [run] mode in a diagram file -----------------------------------------------------------


def test_the_files_run_mode_is_read_and_used(tmp_path, capsys):
    text = LTI.format(mode='mode = "accelerated"')
    loaded = loads_diagram(text)
    assert loaded.mode == "accelerated"
    assert loads_diagram(LTI.format(mode="")).mode == "auto"  # the default
    normal = loaded.run(mode="normal")
    accelerate._LAST.clear()
    fast = loaded.run()  # the file's mode
    assert last_build()["library"]  # the accelerated loop ran
    np.testing.assert_allclose(fast["lag.y"], normal["lag.y"], rtol=0, atol=1e-12)
    path = tmp_path / "lti.toml"
    path.write_text(text)
    assert main(["simulate", str(path)]) == 0
    assert "accelerated mode" in capsys.readouterr().out
    assert main(["simulate", str(path), "--mode", "normal"]) == 0  # the command line wins
    assert "accelerated mode" not in capsys.readouterr().out


@pytest.mark.parametrize("value", ['"fast"', "1", '["accelerated"]'])
def test_a_bad_run_mode_names_the_line_and_the_accepted_values(value):
    text = LTI.format(mode=f"mode = {value}")
    line = text.splitlines().index(f"mode = {value}") + 1
    with pytest.raises(DiagramFileError) as caught:
        loads_diagram(text, source="loop.toml")
    message = str(caught.value)
    shown = value.replace('"', "'")  # the value as Python writes it: 'fast', 1, ['accelerated']
    assert message == (
        f"loop.toml:{line}: [run] unknown run mode {shown}; accepted: auto, normal, accelerated"
    )


def test_a_saved_diagram_keeps_its_mode():
    loaded = loads_diagram(LTI.format(mode=""))
    text = diagram_to_toml(loaded.diagram, t_end=0.2, mode="accelerated")
    assert loads_diagram(text).mode == "accelerated"
    assert "mode" not in diagram_to_toml(loaded.diagram, t_end=0.2).split("[blocks")[0]
    with pytest.raises(
        ValueError, match="^unknown run mode 'fast'; accepted: auto, normal, accelerated$"
    ):
        diagram_to_toml(loaded.diagram, t_end=0.2, mode="fast")


# -- weight_check's public limit ------------------------------------------------------------


def test_weight_check_has_a_read_only_limit_that_the_accelerated_path_uses():
    check = weight_check(25.0)
    assert isinstance(check, WeightCheck) and check.limit == 25.0
    with pytest.raises(AttributeError):
        check.limit = 1.0
    assert vectorised_form(check) == ("w", 25.0)  # its declared vectorised form

    class Louder(WeightCheck):
        def __call__(self, block):  # a different test: not the vectorised one
            return "always"

    assert vectorised_form(Louder(25.0)) is None
    assert vectorised_form(lambda block: None) is None
    with pytest.raises(TypeError, match="limit must be a number"):
        weight_check("1e6")


# -- the compiled-library cache shared by processes -----------------------------------------

_C_SOURCE = "double twice(double x) { return 2.0 * x; }\n"


def test_a_library_is_written_under_a_temporary_name_and_renamed(tmp_path, monkeypatch):
    import nnpid_cosim.plants.compiled as compiled

    real_run = subprocess.run
    seen = {}

    def compiler(command, **kwargs):
        target = Path(command[command.index("-o") + 1])
        final = tmp_path / target.name
        result = real_run(command, **kwargs)
        # the compiler writes elsewhere; the final name does not exist yet
        seen["target"], seen["final_existed"] = target, final.exists()
        return result

    monkeypatch.setattr(compiled.subprocess, "run", compiler)
    library = compiled.compile_source(_C_SOURCE, "twice", tmp_path)
    assert seen["target"] != library and seen["target"].parent != library.parent
    assert seen["final_existed"] is False
    assert not seen["target"].exists()  # renamed away, its folder removed
    import ctypes

    twice = ctypes.CDLL(str(library)).twice
    twice.restype, twice.argtypes = ctypes.c_double, [ctypes.c_double]
    assert twice(21.0) == 42.0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        library.name, library.name + ".lock", library.name + ".sha256"  # its size and SHA-256
    ]  # fmt: skip


def test_a_failed_compile_leaves_no_library(tmp_path, monkeypatch):
    import nnpid_cosim.plants.compiled as compiled

    def half_a_library(command, **kwargs):
        Path(command[command.index("-o") + 1]).write_bytes(b"\x7fELF half")  # then it fails
        return subprocess.CompletedProcess(command, 1, "", "cc1: out of memory")

    monkeypatch.setattr(compiled.subprocess, "run", half_a_library)
    with pytest.raises(RuntimeError, match="out of memory"):
        compiled.compile_source(_C_SOURCE, "twice", tmp_path)
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".so"] == []
    assert not any(p.is_dir() for p in tmp_path.iterdir())  # the temporary folder is gone


def test_two_builders_of_one_library_compile_it_once(tmp_path, monkeypatch):
    import nnpid_cosim.plants.compiled as compiled

    real_run = subprocess.run
    calls = []

    def slow_compiler(command, **kwargs):
        calls.append(command)
        time.sleep(0.5)  # the other builder arrives while this one compiles
        return real_run(command, **kwargs)

    monkeypatch.setattr(compiled.subprocess, "run", slow_compiler)
    paths, errors = [], []

    def build():
        try:
            paths.append(compiled.compile_source(_C_SOURCE, "twice", tmp_path))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=build) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(set(paths)) == 1 and paths[0].is_file()
    assert len(calls) == 1  # the others waited on the lock and found the library


def test_reproduce_in_accelerated_mode_writes_the_same_metrics(tmp_path):
    """`reproduce --mode accelerated` on one scenario and controller: the metrics rows equal
    the normal mode's, and run.json records the mode."""
    rows = {}
    for mode in ("normal", "accelerated"):
        out = tmp_path / mode
        argv = ["reproduce", "--quick", "--scenarios", "max-load", "--controllers", "pid",
                "--no-limit", "--jobs", "1", "--mode", mode, "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        assert json.loads((out / "run.json").read_text())["mode"] == mode
        rows[mode] = (out / "metrics.csv").read_text()
    assert rows["accelerated"] == rows["normal"]


def test_reproduce_refuses_the_accelerated_mode_on_the_fmu_plant(tmp_path, capsys):
    argv = ["reproduce", "--plant", "fmu", "--mode", "accelerated", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--mode accelerated:" in err and "FMUBlock" in err
    assert not (tmp_path / "run.json").exists()
