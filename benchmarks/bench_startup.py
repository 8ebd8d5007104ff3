"""Start-up cost of the command line and of the diagram master.

Times, in fresh processes (so nothing is cached in the interpreter; the compiled-code cache
on disk is warm after the first repeat):

* ``import``: ``python -c "import nnpid_cosim.diagram"``;
* ``simulate``: ``nnpid-cosim simulate examples/arm_pid.toml --out x.csv`` (the PID around
  the arm, 5 s), the whole command; and the run alone, the ``wall time`` it prints;

each as the best of ``--repeats`` wall-clock times and child CPU times (user + system,
``resource.getrusage``): on a shared machine the wall time also counts the waits for a core,
the CPU time is what the process itself spent. The load average is printed with the machine
and again at the end.

Usage::

    python benchmarks/bench_startup.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_description  # noqa: E402

EXAMPLE = Path(__file__).parents[1] / "examples" / "arm_pid.toml"


def _timed(argv: list[str]) -> tuple[float, float, str]:
    """(wall s, child CPU s, stdout) of one run of ``argv``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(machine_description(), f"; load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as folder:
        cases = {
            "import nnpid_cosim.diagram": [sys.executable, "-c", "import nnpid_cosim.diagram"],
            "simulate examples/arm_pid.toml": [
                sys.executable, "-m", "nnpid_cosim.cli", "simulate", str(EXAMPLE),
                "--out", str(Path(folder) / "x.csv"),
            ],
        }  # fmt: skip
        for name, argv in cases.items():
            runs = [_timed(argv) for _ in range(args.repeats)]
            line = (f"{name}: best wall {min(r[0] for r in runs):.2f} s, best CPU "
                    f"{min(r[1] for r in runs):.2f} s")  # fmt: skip
            inner = [
                float(m.group(1)) for r in runs if (m := re.search(r"wall time ([\d.]+) s", r[2]))
            ]
            if inner:
                line += f" (the run itself: best {min(inner):.2f} s wall)"
            print(line)
    print(f"load average after: {os.getloadavg()[0]:.1f} (1 min), {os.getloadavg()[1]:.1f} (5 min)")


if __name__ == "__main__":
    main()
