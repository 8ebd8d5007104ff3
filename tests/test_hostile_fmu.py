"""Hostile FMU files: every one ends in a clear FMUError (or a diagram/simulation error) that
names the problem, before anything is extracted or run.

The hostile archives are made from the session's ``RobotArm4.fmu`` (``robot_arm_fmu``
fixture): its model description edited, members dropped or added.
"""

from __future__ import annotations

import re
import stat
import tempfile
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, Gain, Step
from nnpid_cosim.blocks.fmu import FMUBlock, FMUError
from nnpid_cosim.diagram import Diagram, DiagramError, NonFiniteSignalError, SimulationError
from nnpid_cosim.experiments.scenarios import run_scenario
from nnpid_cosim.files.diagram_file import DiagramFileError, loads_diagram


def _members(fmu: Path) -> dict[str, tuple[zipfile.ZipInfo, bytes]]:
    with zipfile.ZipFile(fmu) as z:
        return {i.filename: (i, z.read(i)) for i in z.infolist()}


def _repack(
    fmu: Path,
    out: Path,
    *,
    drop: tuple[str, ...] = (),
    xml: str | None = None,
    extra: dict[str, bytes] | None = None,
) -> Path:
    """A copy of ``fmu`` without the members starting with ``drop``, with another XML and
    extra members (names written verbatim)."""
    with zipfile.ZipFile(out, "w") as z:
        for name, (info, data) in _members(fmu).items():
            if any(name.startswith(d) for d in drop):
                continue
            if name == "modelDescription.xml" and xml is not None:
                data = xml.encode()
            z.writestr(info, data)
        for name, data in (extra or {}).items():
            z.writestr(zipfile.ZipInfo(name), data)
    return out


def _xml(fmu: Path) -> str:
    return _members(fmu)["modelDescription.xml"][1].decode()


# --------------------------------------------------------------------------- the file


def test_a_path_that_does_not_exist(tmp_path):
    with pytest.raises(FileNotFoundError, match="FMUBlock: no FMU at '.*nowhere.fmu'$"):
        FMUBlock(tmp_path / "nowhere.fmu")


def test_a_missing_robot_arm_fmu_names_the_command_that_builds_it(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no FMU at '.*RobotArm4.fmu'; the project's "
                       r"RobotArm4.fmu is built by `nnpid-cosim build-fmu`"):  # fmt: skip
        FMUBlock(tmp_path / "RobotArm4.fmu")


def test_a_missing_default_fmu_is_built(tmp_path, robot_arm_fmu, monkeypatch):
    import nnpid_cosim.fmus as fmus

    default = tmp_path / "cache" / "RobotArm4.fmu"
    built = []
    monkeypatch.setattr(fmus, "default_fmu_path", lambda: default)
    monkeypatch.setattr(fmus, "ensure_fmu", lambda: built.append(1) or robot_arm_fmu)
    block = FMUBlock(default)
    assert built == [1] and block.path == robot_arm_fmu


def test_a_missing_fmu_is_asked_of_the_registered_builders(tmp_path, robot_arm_fmu, monkeypatch):
    """The block library builds nothing itself: a builder registered by a higher layer
    (nnpid_cosim.fmus, the commands) makes the missing file, or says it is not its file."""
    from nnpid_cosim.blocks import missing_files
    from nnpid_cosim.blocks.fmu.block import PROJECT_FMU
    from nnpid_cosim.commands import _build_project_fmu
    from nnpid_cosim.fmus import MODEL_IDENTIFIER, build_missing_default

    assert PROJECT_FMU == f"{MODEL_IDENTIFIER}.fmu"
    assert build_missing_default in missing_files._BUILDERS  # registered by nnpid_cosim.fmus
    asked = []
    monkeypatch.setattr(missing_files, "_BUILDERS", [])
    missing_files.register_builder(lambda path: asked.append(path))  # not its file: None
    missing_files.register_builder(lambda path: robot_arm_fmu if path.name == "a.fmu" else None)
    assert FMUBlock(tmp_path / "a.fmu").path == robot_arm_fmu
    with pytest.raises(FileNotFoundError, match="FMUBlock: no FMU at '.*b.fmu'$"):
        FMUBlock(tmp_path / "b.fmu")
    assert asked == [tmp_path / "a.fmu", tmp_path / "b.fmu"]
    assert _build_project_fmu(tmp_path / "RobotArm4.fmu") is None  # not the default path


def test_a_file_that_is_not_a_zip(tmp_path):
    bad = tmp_path / "text.fmu"
    bad.write_text("this is not an FMU\n")
    with pytest.raises(FMUError, match="text.fmu is not an FMU: it is not a zip archive"):
        FMUBlock(bad)


def test_a_zip_without_model_description(tmp_path, robot_arm_fmu):
    bad = _repack(robot_arm_fmu, tmp_path / "nomd.fmu", drop=("modelDescription.xml",))
    with pytest.raises(FMUError) as info:
        FMUBlock(bad)
    msg = str(info.value)
    assert "nomd.fmu is not an FMU: the archive has no modelDescription.xml at its root" in msg
    assert "binaries/linux64/RobotArm4.so" in msg  # says what the archive holds instead


def test_a_folder_without_model_description(tmp_path):
    with pytest.raises(FMUError, match="is a folder without modelDescription.xml"):
        FMUBlock(tmp_path)


def test_a_malformed_model_description_names_the_line(tmp_path, robot_arm_fmu):
    xml = _xml(robot_arm_fmu).replace("<ModelVariables>", "<ModelVariables", 1)
    line = xml[: xml.index("<ModelVariables")].count("\n") + 1
    bad = _repack(robot_arm_fmu, tmp_path / "malformed.fmu", xml=xml)
    with pytest.raises(FMUError) as info:
        FMUBlock(bad)
    msg = str(info.value)
    assert "malformed.fmu: modelDescription.xml is malformed XML" in msg
    # the unclosed tag is noticed on the next line, where its attributes should be
    assert f"line {line + 1}, column" in msg


def test_a_model_description_that_is_not_fmi(tmp_path, robot_arm_fmu):
    bad = _repack(robot_arm_fmu, tmp_path / "other.fmu", xml="<?xml version='1.0'?><html/>")
    with pytest.raises(FMUError, match="root element <html>, expected <fmiModelDescription>"):
        FMUBlock(bad)


@pytest.mark.parametrize("version", ["1.0", "4.0"])
def test_fmi_versions_other_than_2_and_3_are_refused_by_version(tmp_path, robot_arm_fmu, version):
    xml = _xml(robot_arm_fmu).replace('fmiVersion="2.0"', f'fmiVersion="{version}"', 1)
    bad = _repack(robot_arm_fmu, tmp_path / f"fmi{version}.fmu", xml=xml)
    with pytest.raises(FMUError, match=rf"is an FMI {version} FMU; FMUBlock supports FMI 2.0 "
                       r"and 3.0 \(Co-Simulation and Model Exchange\)"):  # fmt: skip
        FMUBlock(bad)


def test_model_exchange_only_is_used_as_such_and_co_simulation_is_refused(tmp_path, robot_arm_fmu):
    xml = re.sub(r"<CoSimulation[^>]*?/>|<CoSimulation.*?</CoSimulation>", "",
                 _xml(robot_arm_fmu), count=1, flags=re.S)  # fmt: skip
    assert "<CoSimulation" not in xml and "<ModelExchange" in xml
    bad = _repack(robot_arm_fmu, tmp_path / "me.fmu", xml=xml)
    assert FMUBlock(bad).interface == "model-exchange"  # the default falls back to ME
    with pytest.raises(FMUError, match="me.fmu has no co-simulation interface; it has: "
                       "model-exchange"):  # fmt: skip
        FMUBlock(bad, interface="co-simulation")


def test_neither_interface_is_refused(tmp_path, robot_arm_fmu):
    xml = re.sub(r"<(CoSimulation|ModelExchange)[^>]*?/>|<(CoSimulation|ModelExchange).*?</\2>",
                 "", _xml(robot_arm_fmu), flags=re.S)  # fmt: skip
    bad = _repack(robot_arm_fmu, tmp_path / "none.fmu", xml=xml)
    with pytest.raises(FMUError, match="none.fmu has neither a Co-Simulation nor a Model "
                       "Exchange interface"):  # fmt: skip
        FMUBlock(bad)


def test_no_binary_for_this_platform(tmp_path, robot_arm_fmu):
    bad = _repack(robot_arm_fmu, tmp_path / "sources_only.fmu", drop=("binaries/",))
    with pytest.raises(FMUError) as info:
        FMUBlock(bad)
    msg = str(info.value)
    assert f"sources_only.fmu has no binary for this platform ({fmpy.platform})" in msg
    assert "binaries/linux64/RobotArm4.so is missing" in msg
    assert "c-code" in msg and "fmpy compile" in msg  # it ships C sources: says how to go on


# --------------------------------------------------------------------------- zip slip


EVIL_MEMBERS = [
    ("../escaped.txt", "climbs out of the folder with '..'"),
    ("binaries/../../escaped.txt", "climbs out of the folder with '..'"),
    ("/tmp/escaped.txt", "is an absolute path"),
    ("C:/escaped.txt", "names a drive or device"),
    ("..\\escaped.txt", "contains a backslash"),
]


@pytest.mark.parametrize(("member", "reason"), EVIL_MEMBERS)
def test_members_that_climb_out_are_refused_before_anything_is_written(
    tmp_path, robot_arm_fmu, monkeypatch, member, reason
):
    folder = tmp_path / "fmus"
    folder.mkdir()
    evil = _repack(robot_arm_fmu, folder / "evil.fmu", extra={member: b"pwned\n"})
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where fmpy.extract would unpack
    extracted = []
    monkeypatch.setattr(fmpy, "extract", lambda *a, **k: extracted.append(a) or str(temp / "x"))
    with pytest.raises(FMUError) as info:
        FMUBlock(evil)
    msg = str(info.value)
    assert f"evil.fmu is refused: its member {member!r}" in msg
    assert "would be written outside the extraction folder" in msg and reason in msg
    assert "nothing was extracted" in msg
    assert extracted == []  # refused before extraction
    assert list(temp.iterdir()) == []
    assert sorted(p.name for p in tmp_path.rglob("*escaped*")) == []
    assert sorted(p.name for p in folder.iterdir()) == ["evil.fmu"]


def test_a_symbolic_link_member_is_refused(tmp_path, robot_arm_fmu):
    link = zipfile.ZipInfo("resources/link")
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    out = tmp_path / "link.fmu"
    _repack(robot_arm_fmu, out)
    with zipfile.ZipFile(out, "a") as z:
        z.writestr(link, "/etc/passwd")
    with pytest.raises(FMUError, match="member 'resources/link' would be written outside the "
                       r"extraction folder \(it is a symbolic link\)"):  # fmt: skip
        FMUBlock(out)


def test_the_same_archive_without_the_evil_member_is_accepted(tmp_path, robot_arm_fmu):
    block = FMUBlock(_repack(robot_arm_fmu, tmp_path / "clean.fmu"))
    assert set(block.input_ports) == {"u", "tau_d"}
    assert Path(block.unzip_directory, "modelDescription.xml").is_file()


# --------------------------------------------------------------------------- ports


def _renamed_fmu(tmp_path: Path, fmu: Path) -> Path:
    """RobotArm4 whose torque inputs are called torque[1..4], as another tool might."""
    xml = _xml(fmu).replace('name="tau_d[', 'name="torque[')
    return _repack(fmu, tmp_path / "Foreign.fmu", xml=xml)


def test_ports_the_diagram_connects_but_the_fmu_lacks_are_named(tmp_path, robot_arm_fmu):
    with pytest.raises(DiagramError) as info:
        run_scenario("no-load", "pid", plant="fmu", fmu_path=_renamed_fmu(tmp_path, robot_arm_fmu),
                     t_end=0.01)  # fmt: skip
    msg = str(info.value)
    assert "block 'plant' (FMUBlock) has no input port 'tau_d' (input ports: u, torque)" in msg
    assert "the FMU Foreign.fmu has no Real input variable 'tau_d' or 'tau_d[1]'" in msg
    assert "its Real inputs: u[1]..u[4], torque[1]..torque[4]" in msg
    assert "its Real outputs: q[1]..q[4], qd[1]..qd[4], i[1]..i[4]" in msg
    assert "input port 'torque' is not connected" in msg


def test_elements_outputs_as_inputs_and_widths_are_explained(robot_arm_fmu):
    d = Diagram()
    d.add("plant", FMUBlock(robot_arm_fmu))
    d.add("c", Constant(np.zeros(3), unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("c.y", "plant.u")
    d.connect("tau.y", "plant.u[1]", "plant.q")
    with pytest.raises(DiagramError) as info:
        d.check()
    msg = str(info.value)
    assert "width mismatch, output 'c.y' has width 3 but input 'plant.u' has width 4" in msg
    assert "'u[1]' is element 1 of the FMU port 'u' (width 4): connect the whole port 'u'" in msg
    assert "no input port 'q'" in msg and "('q' is an output of the FMU)" in msg
    assert "input port 'tau_d' is not connected" in msg


def test_an_unknown_output_is_named_with_the_available_ones(robot_arm_fmu):
    d = Diagram()
    d.add("plant", FMUBlock(robot_arm_fmu))
    d.add("g", Constant(np.zeros(4), unit="V"))
    d.add("probe", Gain(1.0, width=4, input_unit="rad"))
    d.connect("g.y", "plant.u", "plant.tau_d")
    d.connect("plant.angle", "probe.u")
    with pytest.raises(DiagramError) as info:
        d.check()
    msg = str(info.value)
    assert "has no output port 'angle' (output ports: q, qd, i)" in msg
    assert "no Real output variable 'angle' or 'angle[1]'" in msg
    assert "its Real outputs: q[1]..q[4]" in msg


# --------------------------------------------------------------------------- values and calls


def test_a_parameter_outside_the_model_descriptions_range_is_refused_at_once(robot_arm_fmu):
    with pytest.raises(FMUError, match=r"parameter 'payload' = 60.0 kg is out of range; "
                       r"accepted: \[0, 50\] kg"):  # fmt: skip
        FMUBlock(robot_arm_fmu, parameters={"payload": 60.0})


def test_a_diagram_file_with_a_bad_fmu_parameter_names_the_line(tmp_path, robot_arm_fmu):
    text = f"""connections = []
[run]
t_end = 0.01
[blocks.arm]
type = "FMUBlock"
path = "{robot_arm_fmu}"
parameters = {{ payload = -1.0 }}
"""
    with pytest.raises(DiagramFileError, match=r"d.toml:4: block 'arm' \(FMUBlock\): FMUError: "
                       r".*'payload' = -1.0 kg is out of range"):  # fmt: skip
        loads_diagram(text, source="d.toml")
    missing = text.replace(str(robot_arm_fmu), str(tmp_path / "gone.fmu"))
    with pytest.raises(DiagramFileError, match="d.toml:4: block 'arm' .*no FMU at .*gone.fmu"):
        loads_diagram(missing, source="d.toml")


def _arm_loop(fmu: Path, **parameters) -> tuple[Diagram, FMUBlock]:
    block = FMUBlock(fmu, parameters=parameters)
    d = Diagram(step=1e-3)
    d.add("u", Step(0.05, 0.0, [5.0] * 4, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("plant", block)
    d.connect("u.y", "plant.u")
    d.connect("tau.y", "plant.tau_d")
    return d, block


def test_fmi2_error_in_the_middle_of_a_run(robot_arm_fmu):
    # a Newton tolerance no step can meet once the arm moves: fmi2DoStep returns fmi2Error
    d, block = _arm_loop(robot_arm_fmu, newton_tolerance=1e-20)
    with pytest.raises(SimulationError) as info:
        d.run(0.2)
    err = info.value
    msg = str(err)
    assert err.block == "plant" and err.phase == "step" and err.time == pytest.approx(0.05)
    assert "block 'plant' (FMUBlock) failed in step() at t = 0.05 s" in msg
    assert "fmi2DoStep failed with status 3 (error)" in msg
    assert "the FMU logged: [error]" in msg and "did not converge" in msg
    assert isinstance(err.__cause__, FMUError) and err.__cause__.status == 3
    assert err.result is not None and len(err.result.time) == 51  # t = 0 .. 0.05 s kept
    assert not block.instantiated  # terminated and freed
    record = err.to_dict()
    assert record["cause"] == "FMUError" and record["samples"] == 51
    assert record["time_s"] == pytest.approx(0.05)


def test_an_out_of_range_parameter_the_xml_cannot_express_fails_initialization(robot_arm_fmu):
    d, block = _arm_loop(robot_arm_fmu, gear_ratio=0.0)  # (0, inf): min="0" is inclusive
    with pytest.raises(SimulationError) as info:
        d.run(0.01)
    msg = str(info.value)
    assert "failed in initialize() at t = 0 s" in msg
    assert "parameter gear_ratio = 0 1 is out of range; accepted: (0, inf)" in msg
    assert not block.instantiated


def test_nan_at_the_fmu_input_is_stopped_by_the_master_and_refused_by_the_fmu(robot_arm_fmu):
    class NaNAfter(Constant):
        def outputs(self, t, inputs):
            return {"y": np.full(4, np.nan if t >= 0.01 else 0.0)}

    d = Diagram(step=1e-3)
    d.add("u", NaNAfter(np.zeros(4), unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("plant", FMUBlock(robot_arm_fmu))
    d.connect("u.y", "plant.u")
    d.connect("tau.y", "plant.tau_d")
    stopped = (r"non-finite value \[nan, nan, nan, nan\] at input 'plant.u' \(FMUBlock\) at "
               r"t = 0.01 s, coming from 'u.y'")  # fmt: skip
    with pytest.raises(NonFiniteSignalError, match=stopped):
        d.run(0.05)
    # called directly (no master in between), the FMU itself refuses it with fmi2Error
    block = FMUBlock(robot_arm_fmu)
    block.initialize(0.0)
    try:
        with pytest.raises(FMUError, match=r"fmi2SetReal failed with status 3 \(error\) at "
                           r"t = 0 s; the FMU logged: .*input u\[2\] = nan refused"):  # fmt: skip
            block.step(0.0, 1e-3, {"u": np.array([0.0, np.nan, 0, 0]), "tau_d": np.zeros(4)})
    finally:
        block.terminate()


def test_fmpy_default_logging_survives_a_freed_block(robot_arm_fmu, capsys):
    """fmpy's native logger proxy forwards every FMI 2.0 message to the last Python logger
    registered; a block's logger must not be one that dies with the block (a later FMU with
    fmpy's default callbacks that logs would then call freed memory and crash)."""
    import gc

    import fmpy
    from fmpy.fmi2 import FMU2Slave

    block = FMUBlock(robot_arm_fmu)
    block.initialize(0.0)
    block.terminate()
    del block
    gc.collect()
    md = fmpy.read_model_description(str(robot_arm_fmu))
    unzipped = fmpy.extract(str(robot_arm_fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
    slave.instantiate()  # fmpy's default callbacks
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = next(v.valueReference for v in md.modelVariables if v.name == "u[2]")
    with pytest.raises(fmpy.fmi1.FMICallException):
        slave.setReal([vr], [float("nan")])  # the FMU logs the refusal through the proxy
    slave.terminate()
    slave.freeInstance()
    assert "u[2] = nan refused" in capsys.readouterr().out
