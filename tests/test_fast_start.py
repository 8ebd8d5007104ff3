"""A fast start: the diagram master, a diagram file of the arm and its run import neither
python-control, matplotlib, scipy.signal nor fmpy (they cost seconds; each is imported where
it is used: LinearPlant, as_iosys, plots, FMUBlock). The times are measured in
benchmarks/bench_startup.py, not here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).parents[1] / "examples" / "arm_pid.toml"
HEAVY = ("control", "matplotlib", "scipy.signal", "fmpy")


def _loaded(code: str) -> str:
    probe = f"{code}; import sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_importing_the_master_loads_none_of_them():
    assert _loaded("import nnpid_cosim.diagram, nnpid_cosim.blocks") == "[]"


def test_running_the_arm_example_loads_none_of_them():
    code = (
        "from nnpid_cosim.files.diagram_file import load_diagram; "
        f"load_diagram({str(EXAMPLE)!r}).run(0.01)"
    )
    assert _loaded(code) == "[]"
