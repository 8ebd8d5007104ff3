"""Wall and CPU time of one 5 s closed loop with each model-based baseline, and the cost of
one ``nmpc`` decision.

For ``computed-torque``, ``lqr-i`` and ``nmpc`` (compiled laws; NMPC's solves its QPs every
20 ms) the script runs ``build_diagram(scenario, name).run(5.0)`` on the no-load and the
max-load step in the Python master (``mode="normal"``) and in the compiled loop
(``mode="accelerated"``), and reports the best of ``--repeats`` runs (wall-clock and the
process's CPU time: on a shared machine the wall time also counts the waits for a core).
For ``nmpc`` it also replays the measured angles of one no-load run through a fresh block
and times each call of its compiled law: the decision samples (at most 2 Gauss-Newton QPs
with ``qrqp``) apart from the samples that hold the command.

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


def loop_time(scenario: str, name: str, repeats: int, mode: str) -> tuple[float, float]:
    """Best wall and CPU time (s) of one 5 s closed loop in ``mode``."""
    diagram = build_diagram(scenario, name, seed=100)
    diagram.run(DURATION, mode=mode)  # builds the compiled plant step, the law, the loop
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        diagram.run(DURATION, mode=mode)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def decision_times() -> tuple[np.ndarray, np.ndarray]:
    """Wall time (s) of each call of the compiled nmpc law over one 5 s no-load run, replayed:
    (the decision samples, the held samples)."""
    diagram = build_diagram("no-load", "nmpc", seed=100)
    run = diagram.run(DURATION, mode="accelerated", record=["plant.q", "reference.y"])
    angles, reference = run["plant.q"], run["reference.y"]
    ctrl = NMPC()
    evaluate, r_in, y_in, x_in, x_out = (ctrl._evaluate, ctrl._r_in, ctrl._y_in, ctrl._x_in,
                                         ctrl._x_out)  # fmt: skip
    times = np.empty(len(angles))
    for k, (r, y) in enumerate(zip(reference, angles, strict=True)):
        r_in[:], y_in[:] = r, y
        t0 = time.perf_counter()
        evaluate()
        times[k] = time.perf_counter() - t0
        x_in[:] = x_out
    decision = np.arange(len(times)) % ctrl.samples_per_decision == 0
    return times[decision], times[~decision]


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
            for mode in ("normal", "accelerated"):
                wall, cpu = loop_time(scenario, name, args.repeats, mode)
                rows.append({"controller": name, "scenario": scenario, "mode": mode,
                             "wall_s": wall, "cpu_s": cpu})  # fmt: skip
                print(f"{name:16s} {scenario:9s} {mode:11s} 5 s loop: wall {wall:6.3f} s, "
                      f"CPU {cpu:6.3f} s")  # fmt: skip
    decisions, held = decision_times()
    print(f"nmpc law call (wall): decision median {1e3 * np.median(decisions):.2f} ms, "
          f"largest {1e3 * decisions.max():.2f} ms over {decisions.size} decisions; held "
          f"sample median {1e6 * np.median(held):.1f} us")  # fmt: skip
    load_after = [round(v, 2) for v in os.getloadavg()]
    print(f"load average after: {load_after[0]} {load_after[1]} {load_after[2]}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine_description(), "load": [load, load_after],
                       "loops": rows, "nmpc_decision_ms": {
                           "median": 1e3 * float(np.median(decisions)),
                           "max": 1e3 * float(decisions.max()),
                           "held_median": 1e3 * float(np.median(held))}},
                      fh, indent=2)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
