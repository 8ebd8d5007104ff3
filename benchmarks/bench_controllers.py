"""Cost of one control step (all 4 joints) per controller and cubature rule.

For each registered controller (and, for the CKF-based ones, each cubature rule) the script
warms the controller up on a moving measurement, then times ``step_control(r, y)`` -- the
whole per-sample law for the 4 joints: regressors, sensitivity estimate, time update,
cubature points, actor at every point, critic, SRCKF update, posterior command -- and
reports the median over repeats in microseconds per step, with the machine it ran on.

It also relates NNPID-AC's time to the arithmetic it needs. Per joint and step with
m points and n = 6 weights: points :math:`w + S\\xi_i` (about m n (n+1) flops with S lower
triangular), the actor at every point (about 15 m plus 3 m tanh), the statistics and the
cross covariance (about 2 m n + 6 m) and the rank-one downdate (about n^3 + 10 n): about
6,000 flops for Jia's m = 73 with a tanh counted as one operation, about 10,000 with a
tanh at ~20 (the issue's rough figure is 3,000). The report prints the achieved rate
``4 joints x flops / time`` for both counts, and every step time also in units of one
elementary numpy call on a 4-element array, the per-call overhead that dominates the cost.

Usage::

    python benchmarks/bench_controllers.py [--steps 2000] [--repeats 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

from nnpid_cosim.controllers import make_controller
from nnpid_cosim.plants import Q0_HANGING, Q_REF

#: (label, registry name, overrides)
CASES = [
    ("pid", "pid", {}),
    ("pid-tuned", "pid-tuned", {}),
    ("nnpid", "nnpid", {}),
    ("ckf-nnpid ckf3 (12 pts)", "ckf-nnpid", {}),
    ("ckf-nnpid jia5 (73 pts)", "ckf-nnpid", {"rule": "jia5"}),
    ("ckf-nnpid stroud53 (76 pts)", "ckf-nnpid", {"rule": "stroud53"}),
    ("nnpid-ac jia5 (73 pts)", "nnpid-ac", {}),
    ("nnpid-ac stroud53 (76 pts)", "nnpid-ac-stroud", {}),
    ("nnpid-ac ckf3 (12 pts)", "nnpid-ac", {"rule": "ckf3"}),
    ("nnpid-ac jia5, q=1e-4 cholesky", "nnpid-ac", {"q": 1e-4, "time_update": "cholesky"}),
    ("nnpid-ac jia5, q=1e-4 tria (QR)", "nnpid-ac", {"q": 1e-4, "time_update": "tria"}),
]


def flops_nnpid_ac(m: int, n: int = 6, tanh_cost: int = 1) -> int:
    """Rough flop count of one NNPID-AC step for one joint (see the module docstring)."""
    points = m * n * (n + 1)
    actor = m * (15 + 3 * tanh_cost)
    stats = 2 * m * n + 6 * m
    downdate = n**3 + 10 * n
    return points + actor + stats + downdate


def machine() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "load_average_1_5_15": [round(x, 2) for x in load],
    }


def numpy_call_cost() -> float:
    """Median time (us) of one elementary numpy call on 4-element arrays (``a + b``).

    The controllers' steps are dominated by this per-call overhead, so the step times are
    also reported in units of it (machine- and load-independent to first order).
    """
    a, b = np.ones(4), np.ones(4)
    reps = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(20000):
            a + b  # noqa: B018
        reps.append((time.perf_counter() - t0) / 20000 * 1e6)
    return statistics.median(reps)


def time_controller(name: str, overrides: dict, steps: int, repeats: int) -> list[float]:
    """Microseconds per 4-joint step, one value per repeat."""
    ctrl = make_controller(name, seed=0, **overrides)
    rng = np.random.default_rng(0)
    # a plausible measurement: moving from the hanging pose towards the target
    path = Q0_HANGING + np.linspace(0.0, 1.0, steps)[:, None] * (Q_REF - Q0_HANGING)
    path = path + 1e-4 * rng.standard_normal(path.shape)
    for y in path[:200]:  # warm-up (also leaves the first-sample branches)
        ctrl.step_control(Q_REF, y)
    out = []
    for _ in range(repeats):
        ctrl.initialize(0.0)
        ctrl.step_control(Q_REF, path[0])
        t0 = time.perf_counter()
        for y in path:
            ctrl.step_control(Q_REF, y)
        out.append((time.perf_counter() - t0) / steps * 1e6)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repeat")
    parser.add_argument("--repeats", type=int, default=7, help="repeats (median reported)")
    parser.add_argument("--json", help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    info = machine()
    info["numpy_call_us"] = round(numpy_call_cost(), 3)
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    rows = []
    for label, name, overrides in CASES:
        times = time_controller(name, overrides, args.steps, args.repeats)
        med = statistics.median(times)
        calls = med / info["numpy_call_us"]
        rows.append(
            {"case": label, "median_us_per_step": med, "min_us": min(times), "calls": calls}
        )
        print(f"{label:34s} median {med:8.1f} us/step   min {min(times):8.1f}   "
              f"({1e3 / med:6.1f}x real time at 1 kHz; = {calls:5.0f} numpy calls)")  # fmt: skip
    ac = next(r for r in rows if r["case"].startswith("nnpid-ac jia5 (73"))
    for tanh_cost in (1, 20):
        flops = 4 * flops_nnpid_ac(73, tanh_cost=tanh_cost)
        rate = flops / (ac["median_us_per_step"] * 1e-6)
        print(f"nnpid-ac jia5: {flops // 4} flops/joint/step (tanh = {tanh_cost} flop): "
              f"achieved {rate / 1e6:.1f} Mflop/s")  # fmt: skip
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": info, "steps": args.steps, "results": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
