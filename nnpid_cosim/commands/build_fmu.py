"""Build an FMU: the plant RobotArm4.fmu, a controller FMU with ``--controller``, or a whole
diagram ``build-fmu DIAGRAM.toml``; print its path.

The FMU is generated from CasADi (C by CasADi's CodeGenerator under the project's shared
FMI glue), compiled with gcc and zipped with its C sources. ``--fmi-version 3`` writes
FMI 3.0 (arrays, ``binaries/x86_64-linux``) instead of the default FMI 2.0; with
``--scalars`` its variables are scalars with the FMI 2.0 names (``u[1]``..). Default output:
``fmus/build/`` in a source checkout, else the user cache folder (``$NNPID_COSIM_CACHE/fmus``,
default ``~/.cache/nnpid-cosim/fmus``); FMI 3.0 FMUs in its subfolder ``fmi3/``. Progress
goes to stderr when it is a terminal, the path to stdout. With ``--if-stale`` nothing is
rebuilt when the FMU is newer than every file it is generated from (and, for a controller,
was built with the same seed).

A controller FMU's initial weights come from ``--seed N``, by default
:data:`~nnpid_cosim.fmus.controller.DEFAULT_SEED` (1000), so the same command builds the
same FMU; ``--seed random`` draws a fresh seed. The seed is recorded in the FMU's model
description and printed on stderr.

``build-fmu DIAGRAM.toml`` writes one Co-Simulation FMU of the whole diagram
(:mod:`nnpid_cosim.fmus.diagram_fmu`; default ``<stem>.fmu`` in the FMU folder): every
block needs a symbolic form (else the blocks without one are named, exit status 2); its
inputs and outputs are the file's ``[fmu]`` table (default: no inputs, the ``[run] record``
signals), its parameters the blocks' settings, its step the fused step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from nnpid_cosim.errors import check_choice

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``build-fmu`` options to ``parser``."""
    parser.add_argument(
        "diagram",
        nargs="?",
        type=Path,
        default=None,
        metavar="DIAGRAM.toml",
        help="export this diagram file as one Co-Simulation FMU (every block needs a symbolic "
        "form; inputs and outputs: its [fmu] table, default no inputs and the [run] record "
        "signals; parameters: the blocks' settings) instead of RobotArm4",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="PATH",
        help="where to write the FMU (default: fmus/build/ in a checkout, else "
        "~/.cache/nnpid-cosim/fmus; FMI 3 in a subfolder fmi3/)",
    )
    parser.add_argument(
        "--fmi-version",
        type=int,
        choices=(2, 3),
        default=2,
        help="FMI version of the FMU (default 2)",
    )
    parser.add_argument(
        "--scalars",
        action="store_true",
        help="with --fmi-version 3: scalar variables with the FMI 2 names u[1]..u[4] instead "
        "of arrays (for PathSim, Ecos, fmpy's container FMU; default folder fmi3-scalars/)",
    )
    parser.add_argument(
        "--controller",
        default=None,
        metavar="NAME",
        help="build the controller FMU of a registered controller (pid, pid-tuned, nnpid, "
        "ckf-nnpid, nnpid-ac, nnpid-ac-stroud, pid-search, computed-torque, lqr-i, but not nmpc) "
        "instead of RobotArm4",
    )
    parser.add_argument(
        "--seed",
        type=_seed,
        default=None,
        metavar="N",
        help="seed of a controller's initial weights (its w0 parameters; with --controller): "
        "an int >= 0 (default 1000, so the same command builds the same FMU) or 'random' "
        "(a fresh seed, recorded in the FMU like any other)",
    )
    parser.add_argument(
        "--if-stale",
        action="store_true",
        help="build only when the FMU is missing or older than its sources",
    )


def _seed(text: str) -> int | str:
    """``--seed``: an int >= 0, or ``"random"``."""
    if text == "random":
        return text
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an int >= 0 or 'random', got {text!r}")
    return value


def _progress(start: float, stream=None):
    """A progress callback printing ``build-fmu [  2.4 s] <stage>`` lines to ``stream``
    (default: stderr when it is a terminal, else nothing: logs and pipes stay clean)."""
    stream = stream if stream is not None else (sys.stderr if sys.stderr.isatty() else None)

    def say(text: str) -> None:
        if stream is not None:
            print(f"build-fmu [{time.perf_counter() - start:5.1f} s] {text}", file=stream)

    return say


def run(args: argparse.Namespace) -> int:
    """Build the FMU, print its path, return 0 (a failed build raises ``BuildError``)."""
    from nnpid_cosim.commands import UsageError
    from nnpid_cosim.fmus import build_fmu, default_fmu_path, is_stale

    say = _progress(time.perf_counter())
    recipe = None
    if args.scalars and args.fmi_version != 3:
        raise UsageError(
            "--scalars applies to --fmi-version 3 (FMI 2 variables are always scalars)"
        )
    if args.diagram is not None:
        return _run_diagram(args, say)
    if args.controller is None:
        if args.seed is not None:
            raise UsageError(
                "--seed selects a controller's initial weights: use it with --controller NAME"
            )
        out = args.out or default_fmu_path(fmi_version=args.fmi_version, scalars=args.scalars)
    else:
        from nnpid_cosim.controllers import CONTROLLERS
        from nnpid_cosim.fmus.controller import (
            DEFAULT_SEED,
            controller_identifier,
            controller_recipe,
            description_seed,
            random_seed,
        )

        check_choice("controller", args.controller, CONTROLLERS, error=UsageError)
        from nnpid_cosim.controllers import has_fmu

        if not has_fmu(args.controller):
            exportable = ", ".join(n for n in CONTROLLERS if has_fmu(n))
            raise UsageError(
                f"--controller {args.controller}: it has no controller FMU (its law solves "
                f"QPs, and the FMU's directional derivatives would run through the QP "
                f"solver); exportable: {exportable}"
            )
        if args.seed == "random" and args.if_stale:
            raise UsageError(
                "--seed random draws new weights on every build: it cannot be combined with "
                "--if-stale (give --seed N to keep an FMU built with seed N)"
            )
        if args.seed is None:
            seed, origin = DEFAULT_SEED, "the default; --seed N for others"
        elif args.seed == "random":
            seed, origin = random_seed(), "drawn by --seed random"
        else:
            seed, origin = args.seed, "--seed"
        ident = controller_identifier(args.controller)
        out = Path(args.out or default_fmu_path(ident, args.fmi_version, scalars=args.scalars))
        kept = args.if_stale and not is_stale(out) and _recorded_seed(out) in (None, seed)
        if kept:
            weights = _recorded_seed(out) is not None
        else:
            say(f"making the control law of {args.controller} (seed {seed})")
            recipe = controller_recipe(args.controller, seed=seed)
            weights = description_seed(recipe.table.description) is not None
        if weights:
            print(f"{out.name}: initial weights w0 from seed {seed} ({origin})", file=sys.stderr)
        elif args.seed is not None:
            print(f"{out.name}: {args.controller} has no random initial state: the seed "
                  "changes nothing", file=sys.stderr)  # fmt: skip
    if recipe is None and args.if_stale and not is_stale(out):
        say(f"{Path(out).name} is up to date")
    else:
        build_fmu(
            out, fmi_version=args.fmi_version, recipe=recipe, progress=say, scalars=args.scalars
        )
        say("done")
    print(Path(out).resolve())
    return 0


def _run_diagram(args: argparse.Namespace, say) -> int:
    """``build-fmu DIAGRAM.toml``: the FMU of the whole diagram; print its path."""
    from nnpid_cosim.commands import UsageError
    from nnpid_cosim.diagram import DiagramError
    from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram
    from nnpid_cosim.fmus import build_fmu, default_fmu_path
    from nnpid_cosim.fmus.diagram_fmu import DiagramFmuError, diagram_identifier, diagram_recipe

    path = args.diagram
    if path.suffix != ".toml":
        raise UsageError(f"build-fmu DIAGRAM: expected a diagram file ending in .toml, got "
                         f"'{path}'")  # fmt: skip
    for flag, given in (("--controller", args.controller), ("--seed", args.seed),
                        ("--if-stale", args.if_stale or None)):  # fmt: skip
        if given is not None:
            raise UsageError(f"{flag} does not apply to a diagram FMU (build-fmu DIAGRAM.toml; "
                             "a controller's seed is the diagram file's)")  # fmt: skip
    try:
        loaded = load_diagram(path)
        say(f"making the fused step of {path.name}")
        recipe = diagram_recipe(loaded)
    except (DiagramFileError, DiagramFmuError) as exc:
        raise UsageError(str(exc)) from None
    except DiagramError as exc:
        raise UsageError(f"{path}: {exc}") from None
    ident = diagram_identifier(path)
    out = Path(args.out or default_fmu_path(ident, args.fmi_version, scalars=args.scalars))
    build_fmu(out, fmi_version=args.fmi_version, recipe=recipe, progress=say,
              scalars=args.scalars)  # fmt: skip
    say("done")
    print(out.resolve())
    return 0


def _recorded_seed(path: Path) -> int | str | None:
    """The seed recorded in the controller FMU at ``path``, ``None`` if it records none,
    ``"unreadable"`` if it is not an FMU (it is then rebuilt)."""
    from nnpid_cosim.fmus.controller import recorded_seed

    try:
        return recorded_seed(path)
    except ValueError:
        return "unreadable"
