"""Cost of one 1 ms plant step (4 joints) for each stepping scheme and backend.

Run: ``python benchmarks/bench_plant.py``. Prints the median over repeats of the time of
one ``ArmPlant.step`` (microseconds), with the machine it ran on.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from machine import machine_description  # noqa: E402

from nnpid_cosim.plants import Q0_HANGING, ArmParameters, ArmPlant  # noqa: E402

CASES = [
    ("radau5", 1),
    ("radau5", 2),
    ("radau5", 5),
    ("quasi-static", 1),
    ("quasi-static", 5),
]


def time_per_step(plant: ArmPlant, steps: int = 500, repeats: int = 7) -> float:
    """Median wall time of one step (us) over ``repeats`` runs of ``steps`` steps."""
    u = np.array([2.0, -3.0, 1.0, 0.5])
    tau = np.zeros(4)
    samples = []
    for _ in range(repeats):
        x = plant.initial_state(Q0_HANGING)
        start = time.perf_counter()
        for _ in range(steps):
            x = plant.step(x, u, tau)
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return float(np.median(samples))


def main() -> None:
    print(f"machine: {machine_description()}")
    print("one 1 ms plant step, 4 joints, payload 2 kg (median of 7 x 500 steps)")
    print(f"{'scheme':<14}{'substeps':>9}{'compiled C (us)':>18}{'CasADi VM (us)':>17}")
    params = ArmParameters(payload=2.0)
    for scheme, substeps in CASES:
        row = [scheme, substeps]
        for backend in ("compiled", "casadi"):
            plant = ArmPlant(params, scheme=scheme, substeps=substeps, backend=backend)
            time_per_step(plant, steps=20, repeats=1)  # warm-up
            row.append(time_per_step(plant, steps=500 if backend == "compiled" else 100))
        print(f"{row[0]:<14}{row[1]:>9}{row[2]:>18.1f}{row[3]:>17.1f}")


if __name__ == "__main__":
    main()
