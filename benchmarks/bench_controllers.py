"""Cost of one control step (all 4 joints) per controller, compiled against CasADi's virtual
machine, and the wall time of one 5 s closed loop (plant + controller + master).

For each registered controller (and a few rule variants) the script builds the block with
``backend="compiled"`` (the CasADi law compiled to C, the default) and ``backend="casadi"``
(the same law in CasADi's virtual machine: the fallback without a C compiler), warms it up
on a moving measurement and times

* ``law``: one evaluation of the compiled function alone (ctypes call, no Python work);
* ``block``: ``outputs(t, inputs)`` + ``step(t, h, inputs)`` as the master calls them, with
  the master's read-only input views;
* ``5 s loop``: ``build_diagram("no-load", name).run(5.0, mode="normal")``: the Python
  master, the arm (``ArmPlantBlock``, compiled Radau step), the controller block with the
  backend and the sources, 5,001 samples (the accelerated mode is timed by
  ``bench_master.py``);
  wall-clock and CPU time (``time.process_time``, the process's own CPU time: what the run
  costs on an idle machine; on a shared one the wall time also counts the waits for a core).

Every figure is the best of ``--repeats`` chunks (the machine is shared: the minimum is the
figure least disturbed by other load); the per-step figures are CPU time. The machine line
includes the load average.

Usage::

    python benchmarks/bench_controllers.py [--steps 500] [--repeats 15] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from nnpid_cosim.constants import DURATION, STEP
from nnpid_cosim.controllers import make_controller
from nnpid_cosim.experiments.scenarios import build_diagram
from nnpid_cosim.plants import Q0_HANGING, Q_REF

sys.path.insert(0, str(Path(__file__).parent))
from machine import machine_description  # noqa: E402

#: (label, registry name, overrides)
CASES = [
    ("pid", "pid", {}),
    ("pid-tuned", "pid-tuned", {}),
    ("nnpid", "nnpid", {}),
    ("ckf-nnpid (ckf3, 12 pts)", "ckf-nnpid", {}),
    ("ckf-nnpid jia5 (73 pts)", "ckf-nnpid", {"rule": "jia5"}),
    ("nnpid-ac (jia5, 73 pts)", "nnpid-ac", {}),
    ("nnpid-ac-stroud (76 pts)", "nnpid-ac-stroud", {}),
    ("nnpid-ac ckf3 (12 pts)", "nnpid-ac", {"rule": "ckf3"}),
]


def best_of(fn, n: int, repeats: int) -> float:
    """Smallest mean CPU time (us) of ``n`` calls of ``fn`` over ``repeats`` chunks."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - t0) / n)
    return best * 1e6


def warmed(name: str, overrides: dict, backend: str):
    ctrl = make_controller(name, seed=100, backend=backend, **overrides)
    path = Q0_HANGING + np.linspace(0.0, 1.0, 200)[:, None] * (Q_REF - Q0_HANGING)
    for y in path:  # leaves the first-sample branches
        ctrl.step_control(Q_REF, y)
    return ctrl


def block_time(ctrl, n: int, repeats: int) -> float:
    """us per outputs() + step() with the master's read-only input views."""
    inputs = {"r": np.array(Q_REF, dtype=float), "y": np.array(Q0_HANGING, dtype=float) + 0.1}
    for v in inputs.values():
        v.flags.writeable = False
    clock = [0.0]

    def one():
        t = clock[0]
        ctrl.outputs(t, inputs)
        ctrl.step(t, STEP, inputs)
        clock[0] = t + STEP

    return best_of(one, n, repeats)


def loop_time(name: str, overrides: dict, backend: str, repeats: int) -> tuple[float, float]:
    """Wall and CPU time (s, each the best of ``repeats``) of one 5 s no-load closed loop."""
    options = {**overrides, "backend": backend}
    diagram = build_diagram("no-load", name, seed=100, controller_options=options)
    diagram.run(0.01, mode="normal")  # builds the plant's compiled step
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        diagram.run(DURATION, mode="normal")
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="steps per timed chunk")
    parser.add_argument("--repeats", type=int, default=15, help="chunks (best reported)")
    parser.add_argument("--loop-repeats", type=int, default=5, help="5 s runs (best reported)")
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    load = [round(v, 2) for v in os.getloadavg()]
    print(f"{machine_description()}; load average {load[0]} {load[1]} {load[2]}")
    print(f"{'':26s} {'law C':>8s} {'block C':>8s} {'block VM':>9s} {'speed-up':>8s}"
          f" {'5 s loop C':>19s} {'5 s loop VM':>12s}")  # fmt: skip
    print(f"{'controller':26s} {'(us per 4-joint step, CPU)':>36s}"
          f" {'wall (s)':>10s} {'CPU (s)':>8s} {'wall (s)':>12s}")  # fmt: skip
    rows = []
    for label, name, overrides in CASES:
        compiled = warmed(name, overrides, "compiled")
        reference = warmed(name, overrides, "casadi")
        law_us = best_of(compiled._evaluate, args.steps, args.repeats)
        block_c = block_time(compiled, args.steps, args.repeats)
        block_n = block_time(reference, max(args.steps // 10, 20), max(args.repeats // 3, 3))
        loop_c, loop_c_cpu = loop_time(name, overrides, "compiled", args.loop_repeats)
        loop_n = loop_time(name, overrides, "casadi", 1)[0]
        rows.append({"case": label, "law_us": law_us, "block_compiled_us": block_c,
                     "block_vm_us": block_n, "loop_compiled_s": loop_c,
                     "loop_compiled_cpu_s": loop_c_cpu, "loop_vm_s": loop_n})  # fmt: skip
        print(f"{label:26s} {law_us:8.2f} {block_c:8.2f} {block_n:9.1f} {block_n / block_c:7.0f}x"
              f" {loop_c:10.3f} {loop_c_cpu:8.3f} {loop_n:12.3f}")  # fmt: skip
    load_after = [round(v, 2) for v in os.getloadavg()]
    print(f"load average after: {load_after[0]} {load_after[1]} {load_after[2]}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine_description(), "load": [load, load_after],
                       "results": rows}, fh, indent=2)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
