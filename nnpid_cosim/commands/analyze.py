"""Classical analysis of the plant linearised at each scenario's target.

Per distinct linearised plant (scenarios that differ only in a disturbance pulse or in
measurement noise share one) and joint: the poles of the channel u_j -> q_j, the gain and
phase margins of the loop with the PID controllers (default pid and pid-tuned; only
fixed-gain PIDs can be analysed) and the closed loop's stability; printed as a table and
written to ``DIR/analysis.md`` with Bode plots ``DIR/bode_<scenario>.png`` (one per plant,
named after its first scenario). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.errors import accepted_text, check_choice

from ..analysis.atomic import atomic_write_text
from ..constants import N_JOINTS, STEP
from . import UsageError
from .outputs import save_figure

__all__ = ["add_arguments", "run", "analyze_loops", "pid_gains", "distinct_plants"]

DEFAULT_CONTROLLERS = ("pid", "pid-tuned")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim analyze``."""
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument(
        "--controllers", default=",".join(DEFAULT_CONTROLLERS),
        help="comma-separated PID controllers of the registry (default: pid,pid-tuned)",
    )  # fmt: skip


def pid_gains(controller: str) -> np.ndarray:
    """The registered PID's gains, (4, 3) [Kp V/rad, Ki V/(rad s), Kd V s/rad] per joint.

    Raises
    ------
    ValueError
        For an unknown name, or a controller that is not a fixed-gain PID (a learning
        controller's gains change during a run: there is no one loop to analyse).
    """
    from ..controllers import CONTROLLERS, PID, controller_settings

    check_choice("controller", controller, CONTROLLERS)
    pids = [name for name, (cls, _) in CONTROLLERS.items() if _is_pid(cls, PID)]
    if controller not in pids:
        raise ValueError(
            f"{controller} is not a fixed-gain PID: its gains are learned during the run, so "
            "the classical analysis has no one loop to linearise; " + accepted_text(pids)
        )
    return np.asarray(PID(seed=0, **controller_settings(controller)).effective_gains, float)


def _is_pid(cls: Any, pid: type) -> bool:
    return isinstance(cls, type) and issubclass(cls, pid)


def distinct_plants(scenarios: list[str]) -> dict[tuple[float, tuple[float, ...]], list[str]]:
    """The scenarios grouped by their linearised plant: (payload kg, q_ref rad) -> names."""
    from nnpid_cosim.experiments.scenarios import get_scenario

    plants: dict[tuple[float, tuple[float, ...]], list[str]] = {}
    for name in scenarios:
        s = get_scenario(name)
        plants.setdefault((float(s.payload), tuple(float(v) for v in s.q_ref)), []).append(name)
    return plants


def analyze_loops(
    scenarios: list[str] | None = None,
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS,
    ts: float = STEP,
    *,
    progress: Any = None,
) -> tuple[list[Any], dict[str, tuple[complex, ...]]]:
    """:func:`~nnpid_cosim.analysis.classical.analyze_plant` for every distinct plant of
    the named scenarios (default all) with the named PID controllers.

    Plants are labelled by their scenarios (``"no-load, disturbance, sensor-noise"``).
    Returns (results, poles by plant label). ``progress``: a stream for one line per loop.
    Raises ValueError for a controller :func:`pid_gains` refuses.
    """
    from nnpid_cosim.experiments.scenarios import SCENARIOS

    from ..analysis.classical import analyze_plant

    gains = {c: pid_gains(c) for c in controllers}
    plants = distinct_plants(list(scenarios or SCENARIOS))
    total, done = len(plants) * len(gains) * N_JOINTS, [0]
    start = time.perf_counter()
    results, poles = [], {}
    for (payload, q_ref), names in plants.items():
        label = ", ".join(names)

        def tick(controller: str, joint: int, label: str = label) -> None:
            done[0] += 1
            if progress is not None:
                progress.write(
                    f"analyze: [{done[0]:>2}/{total}] {label}: {controller} joint {joint} "
                    f"(elapsed {time.perf_counter() - start:.0f} s)\n"
                )
                progress.flush()

        rows, p = analyze_plant(payload, q_ref, gains, ts, label=label, on_loop=tick)
        results += rows
        poles[label] = p
    return results, poles


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim analyze``."""
    import matplotlib.pyplot as plt

    from nnpid_cosim.experiments.scenarios import SCENARIOS

    from ..analysis.classical import analysis_markdown, bode_figure

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if not controllers:
        raise UsageError("--controllers needs at least one PID controller (pid, pid-tuned)")
    try:
        gains = {c: pid_gains(c) for c in controllers}
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, poles = analyze_loops(controllers=controllers, progress=sys.stderr)
    text = analysis_markdown(results, poles)
    atomic_write_text(out / "analysis.md", text)
    print(text)
    for (payload, q_ref), names in distinct_plants(list(SCENARIOS)).items():
        print(f"analyze: Bode plots of {', '.join(names)}", file=sys.stderr, flush=True)
        fig = bode_figure(payload, q_ref, gains, label=", ".join(names))
        try:
            save_figure(fig, out / f"bode_{names[0]}.png", dpi=110)
        finally:
            plt.close(fig)
    print(f"written: {out}/analysis.md and {out}/bode_<scenario>.png (one per plant)")
    return 0
