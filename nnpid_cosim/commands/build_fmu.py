"""Build the plant FMU RobotArm4.fmu (FMI 2.0 Co-Simulation + Model Exchange); print its path.

The FMU is generated from the CasADi plant (C by CasADi's CodeGenerator plus a hand-written
FMI 2.0 glue), compiled with gcc and zipped with its C sources. Default output:
``fmus/build/RobotArm4.fmu`` beside the ``nnpid_cosim.fmus`` package. With
``--if-stale`` nothing is rebuilt when the FMU is newer than every file it is generated
from.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``build-fmu`` options to ``parser``."""
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="PATH",
        help="where to write the FMU (default: fmus/build/RobotArm4.fmu)",
    )
    parser.add_argument(
        "--if-stale",
        action="store_true",
        help="build only when the FMU is missing or older than its sources",
    )


def run(args: argparse.Namespace) -> int:
    """Build the FMU, print its path, return 0 (a failed build raises ``BuildError``)."""
    from nnpid_cosim.fmus import build_fmu, ensure_fmu

    path = ensure_fmu(args.out) if args.if_stale else build_fmu(args.out)
    print(Path(path).resolve())
    return 0
