"""Wall and CPU time of one 5 s closed loop with each model-based baseline, and the cost of
one ``nmpc`` decision.

For ``computed-torque``, ``lqr-i`` (compiled laws) and ``nmpc`` (an optimisation every
20 ms) the script runs ``build_diagram(scenario, name).run(5.0)`` on the no-load and the
max-load step in the Python master (``mode="normal"``) and reports the best of
``--repeats`` runs (wall-clock and the process's CPU time: on a shared machine the wall
time also counts the waits for a core). For ``nmpc`` it also times each decision of one
no-load run (``NMPC._solve``: at most 2 Gauss-Newton QPs with ``qrqp``) and gives the
median and the largest.

Usage::

    python benchmarks/bench_baselines.py [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from nnpid_cosim.constants import DURATION
from nnpid_cosim.controllers import NMPC
from nnpid_cosim.experiments.scenarios import build_diagram

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_description  # noqa: E402

NAMES = ("computed-torque", "lqr-i", "nmpc")
SCENARIOS = ("no-load", "max-load")


def loop_time(scenario: str, name: str, repeats: int) -> tuple[float, float]:
    """Best wall and CPU time (s) of one 5 s closed loop."""
    diagram = build_diagram(scenario, name, seed=100)
    diagram.run(0.05)  # builds the compiled plant step and the controller's functions
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        diagram.run(DURATION)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def decision_times() -> np.ndarray:
    """CPU time (s) of every nmpc decision of one 5 s no-load run."""
    ctrl = NMPC()
    times: list[float] = []
    solve = ctrl._solve

    def timed(*args):
        c0 = time.process_time()
        out = solve(*args)
        times.append(time.process_time() - c0)
        return out

    ctrl._solve = timed
    build_diagram("no-load", ctrl).run(DURATION)
    return np.array(times[1:])  # the first builds the solver


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="5 s runs (best reported)")
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    load = [round(v, 2) for v in os.getloadavg()]
    print(f"{machine_description()}; load average {load[0]} {load[1]} {load[2]}")
    rows = []
    for name in NAMES:
        for scenario in SCENARIOS:
            wall, cpu = loop_time(scenario, name, args.repeats)
            rows.append({"controller": name, "scenario": scenario, "wall_s": wall, "cpu_s": cpu})
            print(f"{name:16s} {scenario:9s} 5 s loop: wall {wall:6.2f} s, CPU {cpu:6.2f} s")
    decisions = decision_times()
    print(f"nmpc decision (CPU): median {1e3 * np.median(decisions):.1f} ms, "
          f"largest {1e3 * decisions.max():.1f} ms over {decisions.size} decisions")  # fmt: skip
    load_after = [round(v, 2) for v in os.getloadavg()]
    print(f"load average after: {load_after[0]} {load_after[1]} {load_after[2]}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine_description(), "load": [load, load_after],
                       "loops": rows, "nmpc_decision_ms": {
                           "median": 1e3 * float(np.median(decisions)),
                           "max": 1e3 * float(decisions.max())}}, fh, indent=2)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
