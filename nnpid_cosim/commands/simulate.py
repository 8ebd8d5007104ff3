"""Run a block diagram from a TOML file, or one of the paper's scenarios, and write a CSV.

Diagram mode: ``simulate DIAGRAM.toml [--out run.csv] [--t-end T] [--plot run.png]`` (the
file format is described in nnpid_cosim.files.diagram_file; see examples/). Scenario mode:
``simulate --scenario no-load --controller pid [--plant fmu] [--seed N] [--t-end T] [--out
run.csv]``. A run that fails (a block error, a NaN reaching a block, diverging controller
weights) exits with status 1; with --out the samples computed before the failure are still
written to the CSV, and the error to ``<CSV stem>.error.json`` beside it (what failed, the
block, the port, the time, the number of samples), which a later successful run removes.
A bad diagram file or bad settings exit with status 2 and nothing is run. A recorded signal
that holds a NaN or an Inf no block reads is reported on stderr (``warning: non-finite
values ...``, with the signal and the first time); ``--strict`` makes that exit status 1.

One CSV convention in both modes (SimulationResult.to_csv): a column ``time`` (s), then one
column per recorded signal element, ``block.port`` for a scalar and ``block.port[i]``
(1-based) for a vector, in the signal's SI unit (rad, V, N m; the final values printed on
stdout carry the units). Scenario mode records the closed loop's ``reference.y``,
``plant.q``, ``controller.u``, ``disturbance.y`` (and ``sensor.y``, ... when present).
``--plot PNG`` draws every recorded signal, in both modes.

``--mode`` (both modes; default: a diagram file's ``[run] mode``, else ``auto``):
``accelerated`` runs the whole diagram as one compiled C loop (nnpid_cosim.diagram.accelerate:
the same results; gcc compiles the small fused loop on the first run of a diagram structure,
under a second, cached on disk after that), and refuses a diagram with a block that has no
symbolic form (an FMU, a Python block) with the block named, exit status 2; ``auto`` runs
such a diagram in ``normal`` mode (the Python master) with a note naming the blocks, and
every other diagram accelerated.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ..analysis.atomic import atomic_write_text
from ..constants import DEFAULT_SEED, RUN_MODES
from . import UsageError, build_missing_fmus
from .outputs import diagram_inputs, refuse_inputs_as_outputs, save_figure

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``simulate`` arguments to ``parser``."""
    parser.add_argument(
        "diagram", nargs="?", type=Path, metavar="DIAGRAM.toml", help="diagram file to run"
    )
    parser.add_argument("--out", type=Path, metavar="CSV", help="write the signals to this CSV")
    parser.add_argument(
        "--t-end", type=float, metavar="T", help="end time in s (default: the file's t_end)"
    )
    parser.add_argument("--plot", type=Path, metavar="PNG", help="save a plot of the signals")
    parser.add_argument(
        "--strict", action="store_true",
        help="exit with status 1 when a recorded signal holds a NaN or an Inf that no block "
        "reads (always reported as a warning; the CSV is still written)",
    )  # fmt: skip
    parser.add_argument(
        "--mode", choices=RUN_MODES, default=None,
        help="normal: the Python master; accelerated: the whole diagram as one compiled C "
        "loop (same results; the first run of a structure compiles it); auto: accelerated "
        "when every block can be. Default: the file's [run] mode, else auto",
    )  # fmt: skip
    scenario = parser.add_argument_group("scenario mode (instead of DIAGRAM.toml)")
    scenario.add_argument("--scenario", metavar="S", help="no-load, disturbance, max-load, ...")
    scenario.add_argument("--controller", metavar="C", help="pid, pid-tuned, nnpid, ...")
    scenario.add_argument("--plant", metavar="P", help="analytical (default) or fmu")
    scenario.add_argument(
        "--seed", type=_seed, metavar="N",
        help=f"seed of the run: an int >= 0, or 'random' (drawn and printed); default "
        f"{DEFAULT_SEED}, the one default seed of every random block",
    )  # fmt: skip


class _NonFiniteReport:
    """Collects the run's :class:`~nnpid_cosim.diagram.NonFiniteOutputWarning` and prints it
    on stderr as ``nnpid-cosim simulate: warning: ...``; :meth:`status` is the exit status."""

    def __enter__(self) -> _NonFiniteReport:
        import warnings

        from nnpid_cosim.diagram import NonFiniteOutputWarning

        self._catch = warnings.catch_warnings(record=True)
        self._seen = self._catch.__enter__()
        warnings.simplefilter("always", NonFiniteOutputWarning)
        self._kind = NonFiniteOutputWarning
        self.warned = False
        return self

    def __exit__(self, *exc: Any) -> None:
        self._catch.__exit__(*exc)
        import warnings

        for w in self._seen:
            if issubclass(w.category, self._kind):
                self.warned = True
                print(f"nnpid-cosim simulate: warning: {w.message}", file=sys.stderr)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

    def status(self, strict: bool) -> int:
        """1 with ``--strict`` after a non-finite recorded signal, else 0."""
        return 1 if strict and self.warned else 0


def _seed(text: str) -> int | str:
    """``--seed``: an int >= 0 or ``"random"``."""
    if text == "random":
        return text
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an int >= 0 or 'random', got {text!r}")
    return value


def error_record_path(csv_path: Path) -> Path:
    """Where the error record of a run writing ``csv_path`` goes: ``<stem>.error.json``."""
    return csv_path.with_name(csv_path.stem + ".error.json")


def _write_error_record(csv_path: Path, record: dict[str, Any], **context: Any) -> Path:
    path = error_record_path(csv_path)
    data = {**record, "csv": str(csv_path), **context}
    atomic_write_text(path, json.dumps(data, indent=2, default=str) + "\n")
    return path


def _keep_failed_run(out: Path, partial: Any, record: dict[str, Any], **context: Any) -> str:
    """Write a failed run's samples and its error record; return the note to show.

    A write that fails (a full disk, a read-only folder) is named in the note and in the
    record; the run's own error is kept either way (the caller re-raises it).
    """
    samples = 0 if partial is None else len(partial.time)
    problems = []
    try:
        if partial is not None:
            partial.to_csv(out)
    except OSError as exc:
        problems.append(f"the samples could not be written to {out} ({exc})")
    extra = {"write_errors": problems} if problems else {}
    try:
        path = _write_error_record(out, record, **context, **extra)
    except OSError as exc:
        problems.append(f"the error record could not be written ({exc})")
        return "; ".join(problems)
    if problems:
        return f"{'; '.join(problems)}; the error is in {path}"
    return f"the {samples} samples before it are in {out}, the error in {path}"


def _clear_error_record(csv_path: Path | None) -> None:
    if csv_path is not None:
        error_record_path(csv_path).unlink(missing_ok=True)


def _refuse_overwrites(args: argparse.Namespace, inputs: list[tuple[str, Path]]) -> None:
    """Usage error when --out, --plot or the error record is an input or one another."""
    outputs = {"--out": args.out, "--plot": args.plot}
    if args.out is not None:
        outputs["the error record of --out"] = error_record_path(args.out)
    refuse_inputs_as_outputs(outputs, inputs)


def _format_value(value: Any) -> str:
    try:
        values = [float(v) for v in value]
    except TypeError:
        values = [float(value)]
    return ", ".join(f"{v:.6g}" for v in values)


def _run_diagram(args: argparse.Namespace) -> int:
    from nnpid_cosim.diagram import DiagramError, SimulationError
    from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram

    if args.t_end is not None and not math.isfinite(args.t_end):
        raise UsageError(f"--t-end must be a finite number of seconds, got {args.t_end}")
    build_missing_fmus()  # a file may name the project's FMU before it is built
    try:
        loaded = load_diagram(args.diagram)
    except DiagramFileError as exc:
        raise UsageError(str(exc)) from None
    _refuse_overwrites(args, [("the diagram file", args.diagram), *diagram_inputs(loaded.diagram)])
    t_end = loaded.t_end if args.t_end is None else args.t_end
    mode = loaded.mode if args.mode is None else args.mode
    try:
        with _NonFiniteReport() as report:
            result = loaded.run(t_end, mode=mode)
    except DiagramError as exc:
        raise UsageError(f"{args.diagram}: {exc}") from None
    except SimulationError as exc:
        if args.out is None:
            note = "give --out CSV to keep the samples before the failure and an error record"
        else:
            note = _keep_failed_run(
                args.out, exc.result, exc.to_dict(), diagram=str(args.diagram), t_end_s=t_end,
                complete=False,
            )  # fmt: skip
        if hasattr(exc, "add_note"):
            exc.add_note(note)
        raise
    d = loaded.diagram
    title = loaded.description or str(args.diagram)
    print(
        f"{title}: {len(result.time) - 1} steps of {d.step:g} s, t = {d.t0:g} .. {t_end:g} s, "
        f"{len(d.blocks)} blocks, wall time {result.wall_time:.3g} s"
        f"{_mode_note(getattr(result, 'mode', mode))}"
    )
    _final_values(result)
    if args.out is not None:
        result.to_csv(args.out)
        _clear_error_record(args.out)
        print(f"wrote {args.out} ({len(result.signals)} signals, {len(result.time)} samples)")
    _plot(result, args.plot, title)
    return report.status(args.strict)


def _mode_note(mode: str) -> str:
    """``""`` in normal mode; in accelerated mode what the run spent on its compiled loop."""
    if mode != "accelerated":
        return ""
    from nnpid_cosim.diagram.accelerate import last_build

    build = last_build()
    if build.get("cached", True):
        return ", accelerated mode (compiled loop reused)"
    spent = build.get("build", 0.0) + build.get("generate", 0.0) + build.get("compile", 0.0)
    return f", accelerated mode ({spent:.3g} s of it building the compiled loop)"


def _final_values(result: Any) -> None:
    seeds = getattr(result, "seeds", {})
    if seeds:
        print("seeds: " + ", ".join(f"{name} {seed}" for name, seed in seeds.items()))
    print("final values:")
    for name in result.signals:
        print(f"  {name} = [{_format_value(result[name][-1])}] {result.units[name]}")


def _plot(result: Any, path: Path | None, title: str) -> None:
    if path is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = result.plot(title=title)
    try:
        save_figure(fig, path, dpi=120)
    finally:
        plt.close(fig)
    print(f"wrote {path}")


def _run_scenario(args: argparse.Namespace) -> int:
    if args.controller is None:
        raise UsageError("--scenario needs --controller (pid, pid-tuned, nnpid, ...)")
    from nnpid_cosim.experiments.scenarios import run_scenario

    options: dict[str, Any] = {}
    for key in ("plant", "seed", "t_end", "mode"):
        if getattr(args, key) is not None:
            options[key] = getattr(args, key)
    try:
        with _NonFiniteReport() as report:
            outcome = run_scenario(args.scenario, args.controller, **options)
    except (KeyError, ValueError) as exc:  # unknown scenario, controller or plant; bad t_end
        raise UsageError(str(exc.args[0] if exc.args else exc)) from None
    stopped = bool(getattr(outcome, "diverged", False) or getattr(outcome, "failed", False))
    signals = getattr(outcome, "signals", None)  # the diagram's recorded signals
    kept = None
    if args.out is not None:
        table = signals if signals is not None else outcome
        if stopped:
            record = getattr(outcome, "error_record", None) or {"message": outcome.error}
            kept = _keep_failed_run(
                args.out, table, record, scenario=args.scenario, controller=args.controller,
                complete=False,
            )  # fmt: skip
        else:
            table.to_csv(args.out)
            _clear_error_record(args.out)
    summary = ", ".join(
        f"{key} {getattr(outcome, key)}"
        for key in ("scenario", "controller", "plant", "seed")
        if hasattr(outcome, key)
    )
    wall = getattr(outcome, "wall_time", float("nan"))
    ran = getattr(signals, "mode", options.get("mode", "normal"))
    print(f"{summary}: wall time {wall:.3g} s{_mode_note(ran)}")
    if signals is not None:
        _final_values(signals)
    if args.out is not None:
        print(f"wrote {args.out}")
    if signals is not None:
        _plot(signals, args.plot, f"{args.scenario} with {args.controller}")
    if stopped:
        what = "diverged" if getattr(outcome, "diverged", False) else "failed"
        print(f"nnpid-cosim simulate: the run {what}: {outcome.error}", file=sys.stderr)
        where = kept or "give --out CSV to keep the samples before it and an error record"
        print(where, file=sys.stderr)
        return 1
    return report.status(args.strict)


def run(args: argparse.Namespace) -> int:
    """Run the ``simulate`` command; return the exit status."""
    _refuse_overwrites(args, [("the diagram file", args.diagram)])
    scenario_mode = args.scenario is not None
    if scenario_mode and args.diagram is not None:
        raise UsageError("give either DIAGRAM.toml or --scenario, not both")
    if not scenario_mode:
        extra = [f"--{k}" for k in ("controller", "plant", "seed") if getattr(args, k) is not None]
        if extra:
            raise UsageError(f"{', '.join(extra)} need --scenario")
        if args.diagram is None:
            raise UsageError("give a diagram file (DIAGRAM.toml) or --scenario S --controller C")
        return _run_diagram(args)
    return _run_scenario(args)
