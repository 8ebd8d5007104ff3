"""Classical analysis of the plant linearised at each scenario's target.

Per scenario and joint: the poles of the channel u_j -> q_j, the gain and phase margins
of the loop with the PID baselines (pid, pid-tuned) and the closed loop's stability;
printed as a table and written to ``DIR/analysis.md`` with Bode plots
``DIR/bode_<scenario>.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim analyze``."""
    parser.add_argument("--out", default="results", help="output folder (default: results)")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim analyze``."""
    import matplotlib.pyplot as plt

    from ..analysis.classical import analysis_markdown, analyze_loops, bode_figure
    from ..scenarios import SCENARIOS

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, poles = analyze_loops()
    text = analysis_markdown(results, poles)
    (out / "analysis.md").write_text(text)
    print(text)
    for name in SCENARIOS:
        fig = bode_figure(name, path=out / f"bode_{name}.png")
        plt.close(fig)
    print(f"written: {out}/analysis.md and {out}/bode_<scenario>.png")
    return 0
