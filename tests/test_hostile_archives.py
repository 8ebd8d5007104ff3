"""Hostile SSP and FMU archives: names that climb out, sources that are not in the archive,
zip bombs, transformations, partial wires, and the files the user has that must survive.

The archives without FMUs are written here by hand (an SSD and a few members); the ones
with FMUs start from a diagram of the session's ``RobotArm4.fmu`` exported by ``to_ssp``,
whose SSD is then edited.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, FMUBlock, Gain, Sum
from nnpid_cosim.blocks.fmu import FMUError, check_fmu_archive
from nnpid_cosim.blocks.fmu.archive_limits import ExtractionLimits
from nnpid_cosim.diagram import Diagram
from nnpid_cosim.diagram.ssp import SSPError

NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
)
U = [0.5, -0.25, 1.0, 0.0]  # the arm's input voltages (V)


def _ssd(elements: str) -> str:
    inner = f"<ssd:Elements>{elements}</ssd:Elements>" if elements else ""
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} '
        f'version="1.0" name="s"><ssd:System name="s">{inner}'
        "</ssd:System></ssd:SystemStructureDescription>"
    )


def _component(name: str, source: str = 'source="resources/a.fmu"') -> str:
    return f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" {source}/>'


def _archive(path: Path, ssd: str, members: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for name, data in (members or {"resources/a.fmu": b"not an fmu"}).items():
            z.writestr(name, data)
    return path


@pytest.fixture
def temp_root(tmp_path, monkeypatch):
    """A private temporary folder, to see which folders an import leaves behind."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


@pytest.mark.parametrize("kind", ["relative", "absolute"])
def test_component_names_that_climb_out_are_refused_before_anything_is_written(
    tmp_path, temp_root, kind
):
    victim = tmp_path / "victim.fmu"
    victim.write_bytes(b"precious")
    name = "../../victim" if kind == "relative" else str(tmp_path / "victim")
    ssp = _archive(tmp_path / "evil.ssp", _ssd(_component(name)), {"resources/a.fmu": b"EVIL"})
    with pytest.raises(SSPError, match=re.escape(f"component name {name!r} is refused")):
        Diagram.from_ssp(ssp)
    assert victim.read_bytes() == b"precious"
    assert list(temp_root.iterdir()) == []  # nothing extracted, no folder left


def test_sources_and_nested_systems_are_refused_naming_the_element(tmp_path, temp_root):
    cases = {
        'source="http://example.org/a.fmu"': "component 'c' has the source "
        "'http://example.org/a.fmu', a URI; from_ssp reads FMUs inside the archive only",
        'source="file:///etc/a.fmu"': "component 'c' has the source 'file:///etc/a.fmu', a URI",
        'source="resources/b.fmu"': "component 'c': its source 'resources/b.fmu' is not in "
        "the archive (its FMUs: resources/a.fmu)",
        'source=""': "component 'c' has no source attribute",
    }
    for k, (source, message) in enumerate(cases.items()):
        ssp = _archive(tmp_path / f"s{k}.ssp", _ssd(_component("c", source)))
        with pytest.raises(SSPError, match=re.escape(message)):
            Diagram.from_ssp(ssp)
    nested = _ssd(f'<ssd:System name="inner"><ssd:Elements>{_component("c")}</ssd:Elements>'
                  "</ssd:System>")  # fmt: skip
    with pytest.raises(SSPError, match="element 'inner' is a nested <System>; from_ssp imports"):
        Diagram.from_ssp(_archive(tmp_path / "nested.ssp", nested))
    assert list(temp_root.iterdir()) == []


def test_extraction_limits_are_stated_and_overridable(tmp_path):
    bomb = {"resources/zeros.bin": bytes(3 * 2**20)}  # 3.1 MB of zeros in about 3 KB
    ssp = _archive(tmp_path / "bomb.ssp", _ssd(""), bomb)
    with pytest.raises(SSPError, match=r"member 'resources/zeros.bin' unpacks .* into 3.146 MB "
                       r"\(ratio \d+:1, over the limit of 200:1\)"):  # fmt: skip
        Diagram.from_ssp(ssp)
    with pytest.raises(SSPError, match="the diagram has no blocks"):  # past the limits
        Diagram.from_ssp(ssp, limits=ExtractionLimits(max_ratio=1e6))
    with pytest.raises(SSPError, match=r"unpacks to 3.146 MB, over the limit of 1 MB"):
        Diagram.from_ssp(ssp, limits=ExtractionLimits(max_total_bytes=10**6, max_ratio=1e6))
    with pytest.raises(
        SSPError, match=r"its SystemStructure.ssd is 0\.\d+ kB, over the limit of 0.1 kB"
    ):
        Diagram.from_ssp(ssp, limits=ExtractionLimits(max_description_bytes=100, max_ratio=1e6))
    fmu = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>" + " " * 2**21)
    with pytest.raises(FMUError, match=r"bomb.fmu is refused: its member 'modelDescription.xml'"
                       r" unpacks .* \(ratio \d+:1, over the limit of 200:1\)"):  # fmt: skip
        check_fmu_archive(fmu)
    with pytest.raises(FMUError, match=r"its modelDescription.xml is 2.097 MB, over the limit of "
                       r"1 kB"):  # fmt: skip
        check_fmu_archive(fmu, ExtractionLimits(max_description_bytes=1000, max_ratio=1e9))
    with pytest.raises(ValueError, match="ExtractionLimits.max_ratio must be a number > 0, got 0"):
        ExtractionLimits(max_ratio=0)


# ------------------------------------------------------------------ archives with the arm FMU


def _arm_loop(fmu: Path, u: list[float] = U) -> Diagram:
    d = Diagram()
    d.add("ref", Constant(u, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", FMUBlock(fmu))
    d.connect("ref.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


@pytest.fixture(scope="module")
def arm_ssp(robot_arm_fmu, tmp_path_factory):
    return _arm_loop(robot_arm_fmu).to_ssp(tmp_path_factory.mktemp("arm") / "arm.ssp")


def _edited(ssp: Path, out: Path, edit) -> Path:
    """A copy of ``ssp`` whose SSD text is ``edit(text)``."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            dst.writestr(info, data)
    return out


def _wire(element: int) -> str:
    return f'startConnector="ref.y[{element}]" endElement="arm" endConnector="u[{element}]"'


def test_to_ssp_refuses_to_overwrite_an_fmu_the_diagram_reads(robot_arm_fmu, tmp_path):
    victim = tmp_path / "victim.fmu"
    victim.write_bytes(robot_arm_fmu.read_bytes())
    d = _arm_loop(victim)
    with pytest.raises(SSPError, match=re.escape(f"to_ssp: {victim} is the FMU of block 'arm', "
                       "which the diagram reads; refusing to overwrite it")):  # fmt: skip
        d.to_ssp(victim)
    assert victim.read_bytes() == robot_arm_fmu.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["victim.fmu"]  # no partial file left


def test_the_temporary_folder_goes_with_close_and_with_the_process(arm_ssp, temp_root):
    d = Diagram.from_ssp(arm_ssp)
    (folder,) = temp_root.glob("ssp-*")
    assert sorted(p.name for p in folder.iterdir()) == ["arm.fmu"]
    d.close()
    assert not folder.exists()
    d.close()  # idempotent
    code = (
        "import sys, tempfile; tempfile.tempdir = sys.argv[2]\n"
        "from nnpid_cosim.diagram import Diagram\n"
        "d = Diagram.from_ssp(sys.argv[1])\n"
        "print(len(list(__import__('pathlib').Path(sys.argv[2]).glob('ssp-*'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(arm_ssp), str(temp_root)],
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert out.stdout.strip() == "1"  # the folder existed while the process ran ...
    assert list(temp_root.glob("ssp-*")) == []  # ... and is gone after it exited


def test_a_linear_transformation_is_applied_and_the_others_are_refused(
    arm_ssp, robot_arm_fmu, tmp_path
):
    transform = '<ssc:LinearTransformation factor="2.0" offset="0.5"/>'
    ssp = _edited(arm_ssp, tmp_path / "lin.ssp", lambda t: t.replace(
        f"{_wire(1)}/>", f"{_wire(1)}>{transform}</ssd:Connection>").replace(
        f"{_wire(3)}/>", f'{_wire(3)}><ssc:LinearTransformation factor="-1"/></ssd:Connection>'
    ))  # fmt: skip
    imported = Diagram.from_ssp(ssp)
    gain = imported.blocks["arm_u_transform"]
    assert isinstance(gain, Gain) and gain.k.tolist() == [2.0, 1.0, -1.0, 1.0]
    assert isinstance(imported.blocks["arm_u_transform_sum"], Sum)
    assert imported.blocks["arm_u_transform_offset"].value.tolist() == [0.5, 0.0, 0.0, 0.0]
    # the same arm fed the transformed voltages directly: the same trajectory, bit for bit
    direct = _arm_loop(robot_arm_fmu, [2.0 * U[0] + 0.5, U[1], -U[2], U[3]])
    q_transformed = imported.run(0.02)["arm.q"]
    q_direct = direct.run(0.02)["arm.q"]
    assert np.array_equal(q_transformed, q_direct) and np.ptp(q_direct[:, 0]) > 0
    boolean = (
        '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
        "</ssc:BooleanMappingTransformation>"
    )
    ssp = _edited(arm_ssp, tmp_path / "bool.ssp", lambda t: t.replace(
        f"{_wire(2)}/>", f"{_wire(2)}>{boolean}</ssd:Connection>"))  # fmt: skip
    with pytest.raises(SSPError, match=re.escape(
        "connection .ref.y[2] -> arm.u[2] has a BooleanMappingTransformation; from_ssp "
        "applies LinearTransformation only"
    )):  # fmt: skip
        Diagram.from_ssp(ssp)


def test_a_partially_wired_array_connector_is_refused_naming_the_elements(arm_ssp, tmp_path):
    def drop(text: str) -> str:
        for k in (2, 3, 4):
            text = text.replace(f"<ssd:Connection {_wire(k)}/>", "")
        return text

    ssp = _edited(arm_ssp, tmp_path / "partial.ssp", drop)
    with pytest.raises(SSPError, match=re.escape(
        "the connections ref.y -> arm.u wire only u[1] of the 4-wide input 'arm.u'; not "
        "wired: u[2], u[3], u[4]"
    )):  # fmt: skip
        Diagram.from_ssp(ssp)
