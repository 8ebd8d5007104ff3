"""How long ``nnpid-cosim sweep --dry-run`` takes to answer, for specs of any size.

Each spec is read (``load_spec``) and counted as the dry run counts it (``_dry_run_counts``:
expanded exactly up to 2,000 runs, computed from the spec's sizes above, refused over
10^7 runs); the time is that of reading and counting, in this process (the command adds
its start-up: importing numpy, scipy and casadi, 1-10 s on a loaded machine, the same for
every spec). The cases: a small grid (exact), 800,000 runs (counted), 24 million runs and
10^8 seeds (refused), and the largest spec that is expanded exactly (2,000 runs).

Usage::

    python benchmarks/bench_dry_run.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_description  # noqa: E402

from nnpid_cosim.commands.sweep import _dry_run_counts  # noqa: E402
from nnpid_cosim.experiments.sweep import SpecError, SweepError, load_spec  # noqa: E402

HEAD = 'name = "bench"\ncontrollers = ["pid", "nnpid-ac"]\nscenarios = ["no-load"]\n'
CASES = {
    "small grid (8 runs, exact)": "seeds = [1, 2]\n[grid]\npayload = [0.0, 2.0]\n",
    "2,000 runs (exact)": "seeds = {first = 0, count = 1000}\n",
    "800,000 runs (counted)": "seeds = {first = 0, count = 400000}\n",
    "24,000,000 runs (refused)": (
        "seeds = {first = 0, count = 4000000}\n[grid]\npayload = [0.0, 1.0, 2.0]\n"
    ),
    "10^8 seeds (refused)": "seeds = {first = 100, count = 100000000}\n",
}


def _time(path: Path) -> tuple[float, str]:
    start = time.perf_counter()
    try:
        per, exact = _dry_run_counts(load_spec(path))
        answer = f"{sum(per.values()):,} runs" + ("" if exact else " (at most)")
    except (SpecError, SweepError) as exc:
        answer = "refused: " + str(exc).split(": ", 1)[-1][:60]
    return time.perf_counter() - start, answer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(machine_description())
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, body in CASES.items():
            path = Path(tmp, "spec.toml")
            path.write_text(HEAD + body + "[run]\nt_end = 0.2\n")
            times, answer = [], ""
            for _ in range(args.repeats):
                seconds, answer = _time(path)
                times.append(seconds)
            print(f"{label:28s} best {min(times):7.3f} s  worst {max(times):7.3f} s  {answer}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
