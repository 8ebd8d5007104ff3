"""A whole diagram as one FMU: ``build-fmu DIAGRAM.toml`` (nnpid_cosim.fmus.diagram_fmu).

The FMU of the closed loop ``examples/arm_pid.toml`` is built once per FMI version through the
command line; ``fmpy.simulate_fmu`` of it must equal ``load_diagram(...).run()`` (what
``nnpid-cosim simulate`` runs) to 1e-12 rad on every recorded output, and ``fmpy validate``
must find nothing. A small diagram with an ``[fmu]`` input (no arm: it compiles in a second)
driven by fmpy's input equals the same diagram driven by a Step block in Python, and declares
its feedthrough. Parameters set through fmpy change the run as the same change in the file.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")
if not shutil.which("gcc") and not shutil.which("cc"):
    pytest.skip("a C compiler is needed to build FMUs", allow_module_level=True)

import fmpy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from nnpid_cosim.cli import main  # noqa: E402
from nnpid_cosim.controllers.laws import law_of  # noqa: E402
from nnpid_cosim.files.diagram_file import load_diagram, loads_diagram  # noqa: E402
from nnpid_cosim.fmus import build_fmu  # noqa: E402
from nnpid_cosim.fmus.diagram_fmu import DiagramFmuError, diagram_recipe  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ARM_PID = ROOT / "examples" / "arm_pid.toml"

#: an [fmu] input k.u (width 2) through a gain into an accumulator: acc.y = k u + z, z its delay
SMALL = """
description = "an accumulator of a gained input"
connections = ["k.y -> acc.u1", "z.y -> acc.u2", "acc.y -> z.u"]

[run]
step = 1e-3
t_end = 0.3

[fmu]
inputs = ["k.u"]
outputs = ["acc.y", "z.y[2]"]

[blocks.k]
type = "Gain"
k = [2.0, -0.5]
input_unit = "V"

[blocks.acc]
type = "Sum"
signs = "++"
width = 2
unit = "V"

[blocks.z]
type = "UnitDelay"
initial = [0.25, -1.0]
unit = "V"
"""
#: the same diagram driven by a Step in Python instead of the FMU input
SMALL_DRIVEN = (
    SMALL.replace('connections = ["k.y', 'connections = ["src.y -> k.u", "k.y').replace(
        '[fmu]\ninputs = ["k.u"]\noutputs = ["acc.y", "z.y[2]"]\n', ""
    )
    + """
[blocks.src]
type = "Step"
time = 0.1005
initial = [1.0, 2.0]
final = [-1.0, 0.5]
unit = "V"
"""
)


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def arm_pid_fmu(request, tmp_path_factory) -> tuple[int, Path]:
    """(FMI version, the FMU of examples/arm_pid.toml built by ``build-fmu``)."""
    out = tmp_path_factory.mktemp(f"dfmu{request.param}") / "arm_pid.fmu"
    status = main(["build-fmu", str(ARM_PID), "--fmi-version", str(request.param), "--out",
                   str(out)])  # fmt: skip
    assert status == 0
    return request.param, out


@pytest.fixture(scope="module")
def arm_pid_run():
    return load_diagram(ARM_PID).run()


@pytest.fixture(scope="module")
def small_fmu(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("small")
    (folder / "small.toml").write_text(SMALL)
    return build_fmu(
        folder / "small.fmu", recipe=diagram_recipe(load_diagram(folder / "small.toml"))
    )


def _names(result) -> list[str]:
    return list(result.dtype.names[1:])


def test_closed_loop_equals_the_python_run(arm_pid_fmu, arm_pid_run):
    version, path = arm_pid_fmu
    result = fmpy.simulate_fmu(str(path), output_interval=1e-3)
    record = ["reference.y", "arm.q", "ctl.u", "dist.y"]
    # the outputs are the [run] record signals, named as in the CSV (FMI 3.0: the arrays)
    assert _names(result) == (arm_pid_run.column_names(record) if version == 2 else record)
    assert np.array_equal(result["time"], arm_pid_run.time)
    for name in _names(result):
        difference = np.abs(np.asarray(result[name]) - arm_pid_run[name])
        assert np.max(difference) <= 1e-12, (version, name)
    moved = result["arm.q[2]"] if version == 2 else result["arm.q"][:, 1]
    assert np.ptp(moved) > 0.5  # the arm moved: the comparison means something


def test_fmpy_validate_finds_nothing(arm_pid_fmu):
    _, path = arm_pid_fmu
    assert validate_fmu(str(path)) == []


def test_parameters_are_the_blocks_settings(arm_pid_fmu):
    version, path = arm_pid_fmu
    md = fmpy.read_model_description(str(path))
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    if version == 2:
        assert params["arm.payload"].start == "0.0" and params["arm.payload"].max == "50.0"
        kp = law_of(load_diagram(ARM_PID).diagram.blocks["ctl"]).parameters
        assert params["ctl.kp[2]"].start == repr(next(q.value for q in kp if q.name == "kp[2]"))
        assert params["dist.amplitude[1]"].start == "-10.0"
    else:
        assert {"arm.payload", "ctl.kp", "dist.amplitude", "reference.value"} <= set(params)
    assert "ctl.ts" not in params  # the schedule is fixed at build
    assert "ctl seed 100" in md.description


def test_a_parameter_set_through_fmpy_equals_the_same_change_in_the_file(arm_pid_fmu, arm_pid_run):
    version, path = arm_pid_fmu
    text = ARM_PID.read_text()
    assert "payload = 0.0" in text
    changed = loads_diagram(text.replace("payload = 0.0", "payload = 2.0")).run(t_end=2.2)
    result = fmpy.simulate_fmu(
        str(path), output_interval=1e-3, stop_time=2.2, start_values={"arm.payload": 2.0}
    )
    for name, j in (("arm.q", 1), ("ctl.u", 2)):
        got = result[f"{name}[{j + 1}]"] if version == 2 else result[name][:, j]
        assert np.max(np.abs(got - changed[name][:, j])) <= 1e-12, name
    q2 = result["arm.q[2]"] if version == 2 else result["arm.q"][:, 1]
    assert np.max(np.abs(q2 - arm_pid_run["arm.q[2]"][: len(result)])) > 1e-3  # it mattered


def test_an_fmu_input_driven_by_fmpy_equals_the_diagram_driven_in_python(small_fmu, tmp_path):
    times = np.array([0.0, 0.1005, 0.1005, 1.0])
    signals = np.zeros(4, dtype=[("time", float), ("k.u[1]", float), ("k.u[2]", float)])
    signals["time"] = times
    signals["k.u[1]"] = [1.0, 1.0, -1.0, -1.0]
    signals["k.u[2]"] = [2.0, 2.0, 0.5, 0.5]
    result = fmpy.simulate_fmu(str(small_fmu), input=signals, output_interval=1e-3)
    reference = loads_diagram(SMALL_DRIVEN).run()
    assert _names(result) == ["acc.y[1]", "acc.y[2]", "z.y[2]"]
    assert np.array_equal(result["z.y[2]"], reference["z.y[2]"])  # the state: exact
    # acc.y depends on the input in the same sample (feedthrough). fmpy records the outputs
    # at t_k right after the step, before it applies the input of t_k: so at the one sample
    # where the input jumped (t = 0.101 s) it records k u_old + z, the Python run k u_new + z
    jump = 101
    for name, change in (("acc.y[1]", 2.0 * (1.0 - -1.0)), ("acc.y[2]", -0.5 * (2.0 - 0.5))):
        others = np.arange(len(result)) != jump
        assert np.array_equal(result[name][others], reference[name][others]), name
        assert result[name][jump] - reference[name][jump] == change, name
    assert result["acc.y[1]"][-1] < 0.0 < result["acc.y[1]"][100]  # the step reached it


def test_the_feedthrough_is_declared_from_the_fused_step(small_fmu):
    md = fmpy.read_model_description(str(small_fmu))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps == {"acc.y[1]": ["k.u[1]"], "acc.y[2]": ["k.u[2]"], "z.y[2]": []}
    assert validate_fmu(str(small_fmu)) == []


def test_a_step_that_is_not_whole_diagram_steps_is_refused(small_fmu, tmp_path, capsys):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    unzipped = fmpy.extract(str(small_fmu), str(tmp_path / "x"))
    md = fmpy.read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="small",
                      instanceName="s")  # fmt: skip

    def log(env, name, status, category, message):  # noqa: ANN001 - ctypes callback
        print(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    slave.instantiate(callbacks=callbacks)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.setReal([vr["k.u[1]"], vr["k.u[2]"]], [1.0, 2.0])
    slave.doStep(0.0, 2e-3)  # two diagram steps, the input held: z2 = -1 - 0.5 * 2 * 2
    assert slave.getReal([vr["z.y[2]"]]) == [-3.0]
    with pytest.raises(FMICallException):
        slave.doStep(2e-3, 1.5e-3)
    assert "communicationStepSize = 0.0015 s is not a whole number of diagram steps " \
        "(0.001 s)" in capsys.readouterr().out  # fmt: skip
    assert slave.getReal([vr["z.y[2]"]]) == [-3.0]  # the refused step changed nothing
    slave.terminate()
    slave.freeInstance()


def _refusal(text: str) -> str:
    with pytest.raises(DiagramFmuError) as info:
        diagram_recipe(loads_diagram(text))
    return str(info.value)


def test_a_block_without_a_symbolic_form_is_refused_by_name():
    text = """
connections = ["c.y -> m.u"]
[run]
t_end = 0.01
[blocks.c]
type = "Constant"
value = 1.0
unit = "V"
[blocks.m]
type = "Drive"
"""
    message = _refusal(text)
    assert message.startswith(
        "build-fmu: a diagram FMU needs a symbolic (CasADi) form of every block; this block "
        "has none: 'm' (Drive). Accepted: Constant; Step;"
    ), message


def test_unknown_and_driven_ports_are_refused_with_the_accepted_ones():
    accepted = "accepted: the input ports no connection drives: k.u"
    assert _refusal(SMALL.replace('inputs = ["k.u"]', 'inputs = ["k.x"]')) == (
        f"[fmu] inputs: 'k.x' is not an input port of the diagram; {accepted}"
    )
    assert _refusal(SMALL.replace('inputs = ["k.u"]', 'inputs = ["k.u[1]"]')) == (
        f"[fmu] inputs: 'k.u[1]' is an element; an FMU input is a whole input port "
        f"('block.port'); {accepted}"
    )
    driven = SMALL.replace('inputs = ["k.u"]', 'inputs = ["z.u"]')
    assert _refusal(driven).startswith(
        "[fmu] inputs: 'z.u' is driven by 'acc.y'; an FMU input must be an input port no "
        "connection drives; accepted: the input ports no connection drives: k.u"
    )
    assert _refusal(SMALL.replace('"z.y[2]"', '"z.q"')) == (
        "[fmu] outputs: no output port, element or logged signal 'z.q'; accepted: the output "
        "ports (widths) z.y (2), fmu_input_k_u.y (2), k.y (2), acc.y (2), an element "
        "'block.port[i]' (1-based)"
    )
    assert _refusal(SMALL.replace('"z.y[2]"', '"z.y[3]"')) == (
        "[fmu] outputs: 'z.y' has elements 1..2 (1-based), not 3"
    )


def test_the_fmu_table_is_checked_in_the_file():
    from nnpid_cosim.files.diagram_file import DiagramFileError

    with pytest.raises(DiagramFileError, match=r"<string>:10: unknown key 'input' in \[fmu\]; "
                                               "accepted: inputs, outputs"):  # fmt: skip
        loads_diagram(SMALL.replace('inputs = ["k.u"]', 'input = ["k.u"]'))
    with pytest.raises(DiagramFileError, match=r"\[fmu\] outputs must be a list of"):
        loads_diagram(SMALL.replace('outputs = ["acc.y", "z.y[2]"]', 'outputs = "acc.y"'))


def test_the_command_line_refusals(tmp_path, capsys):
    assert main(["build-fmu", str(tmp_path / "d.txt")]) == 2
    assert "expected a diagram file ending in .toml, got" in capsys.readouterr().err
    assert main(["build-fmu", str(ARM_PID), "--controller", "pid"]) == 2
    assert "--controller does not apply to a diagram FMU" in capsys.readouterr().err


NOISY = """
description = "a held noisy signal"
connections = ["c.y -> n.u", "n.y -> z.u"]

[run]
step = 1e-3
t_end = 0.05

[blocks.c]
type = "Constant"
value = [1.0, -2.0]

[blocks.n]
type = "MeasurementNoise"
sigma = [0.1, 0.3]
seed = 7
sample_period = 2e-3

[blocks.z]
type = "UnitDelay"
initial = [0.0, 0.0]
"""


def test_noise_draws_are_fixed_at_build_and_the_horizon_is_the_files(tmp_path):
    source = tmp_path / "noisy.toml"
    source.write_text(NOISY)
    path = build_fmu(tmp_path / "noisy.fmu", recipe=diagram_recipe(load_diagram(source)))
    md = fmpy.read_model_description(str(path))
    assert "random draws fixed at build: n seed 7" in md.description
    assert "exogenous samples computed at build up to t = 0.05 s" in md.description
    result = fmpy.simulate_fmu(str(path), output_interval=1e-3)
    reference = load_diagram(source).run()
    for name in _names(result):
        assert np.array_equal(result[name], reference[name]), name
    assert np.ptp(result["n.y[2]"]) > 0.1  # noisy, and held between its 2 ms ticks:
    assert result["n.y[2]"][1] == result["n.y[2]"][0] != result["n.y[2]"][2]
    with pytest.raises(Exception, match="failed"):  # sample 51 is past the tabulated ones
        fmpy.simulate_fmu(str(path), output_interval=1e-3, stop_time=0.06)
