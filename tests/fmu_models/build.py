"""Compile a test model (C + modelDescription.xml) into an FMU with gcc."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
_TYPEDEF = re.compile(r"typedef\s+(fmi[23]Status)\s+(fmi[23]\w+)TYPE\s*\(([^;]*?)\)\s*;", re.S)


@dataclass(frozen=True)
class TestModel:
    """A test model: its identifier, FMI major version and files in this folder."""

    identifier: str
    fmi_major: int
    source: str
    xml: str

    def model_description(self) -> str:
        return (HERE / self.xml).read_text()


BALL2 = TestModel("Ball2", 2, "ball2.c", "ball2.xml")
TANK3 = TestModel("Tank3", 3, "tank3.c", "tank3.xml")
STAIR3 = TestModel("Stair3", 3, "stair3.c", "stair3.xml")
SWITCH3 = TestModel("Switch3", 3, "switch3.c", "switch3.xml")


def _stubs(source: str, major: int) -> str:
    """Definitions returning an error for every FMI function the source does not define."""
    header = Path(fmpy.__file__).parent / "c-code" / f"fmi{major}FunctionTypes.h"
    out = []
    for status, name, args in _TYPEDEF.findall(header.read_text()):
        if re.search(rf"\b{name}\s*\(", source):
            continue
        out.append(f"{status} {name}({' '.join(args.split())}) {{ return fmi{major}Error; }}")
    return "\n".join(out) + "\n"


def build_fmu(model: TestModel, folder: Path, xml: str | None = None) -> Path:
    """Build ``folder/<identifier>.fmu`` (``xml`` replaces the model description)."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise RuntimeError("a C compiler (gcc) is needed to build the test FMUs")
    folder.mkdir(parents=True, exist_ok=True)
    source = (HERE / model.source).read_text()
    full = source + "\n/* generated stubs */\n" + _stubs(source, model.fmi_major)
    src = folder / "sources" / model.source
    src.parent.mkdir(exist_ok=True)
    src.write_text(full)
    platform = fmpy.platform if model.fmi_major == 2 else fmpy.platform_tuple
    binary = folder / "binaries" / platform / f"{model.identifier}{fmpy.sharedLibraryExtension}"
    binary.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [gcc, "-O2", "-std=c99", "-Wall", "-Werror", "-fPIC", "-shared",
         "-fvisibility=hidden", f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(src),
         "-o", str(binary), "-lm"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (folder / "modelDescription.xml").write_text(xml or model.model_description())
    fmu = folder / f"{model.identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for f in (folder / "modelDescription.xml", binary, src):
            z.write(f, f.relative_to(folder).as_posix())
    return fmu
