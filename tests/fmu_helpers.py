"""Helpers shared by the FMU tests (not a test module): the C host, compiled once per call."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

__all__ = ["compile_c_host"]


def compile_c_host(folder: Path) -> Path:
    """``fmus/c/c_host.c`` compiled into ``folder`` (skips the test without gcc)."""
    import fmpy

    from nnpid_cosim.fmus.generate import GLUE_DIR

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is needed for the C host")
    host = folder / "c_host"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}",
         str(GLUE_DIR / "c_host.c"), "-o", str(host), "-ldl"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return host
