"""The :class:`Diagram`: blocks and wires, checked, then run by the co-simulation master."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..blocks.base import Block
from ..constants import DURATION, STEP
from ..element_names import split_element
from ..errors import check_run_mode
from .bounds import check_run_size
from .compile import Connection, _is_number, _Plan, _split_endpoint, compile_plan
from .errors import DiagramError, SimulationError, WatchCheck
from .result import SimulationResult
from .run import _Run
from .subsystem import flatten, outport_aliases
from .watch import UNWATCHED, with_default_watches

if TYPE_CHECKING:
    from ..blocks.fmu.archive_limits import ExtractionLimits

__all__ = ["Diagram"]

_BLOCK_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


class Diagram:
    """A block diagram run by a fixed-step co-simulation master.

    Parameters
    ----------
    step : float
        Communication step h (s), > 0. Default :data:`nnpid_cosim.constants.STEP` (1 ms).
    t0 : float
        Start time (s). Sample k is at ``t0 + k*step``.

    See the module docstring for the semantics.
    """

    def __init__(self, step: float = STEP, t0: float = 0.0) -> None:
        if not _is_number(step) or not math.isfinite(step) or step <= 0:
            raise ValueError(f"step must be a finite number > 0 (s), got {step!r}")
        if not _is_number(t0) or not math.isfinite(t0):
            raise ValueError(f"t0 must be a finite number (s), got {t0!r}")
        self.step = float(step)
        self.t0 = float(t0)
        self._blocks: dict[str, Block] = {}
        self._connections: list[Connection] = []
        self._watches: dict[str, list[WatchCheck]] = {}
        #: cleanups of the temporary files the diagram owns (see :meth:`close`)
        self._finalizers: list[Callable[[], Any]] = []

    # -- building ------------------------------------------------------------------------

    @property
    def blocks(self) -> Mapping[str, Block]:
        """The blocks by name, in the order they were added (a new dict each time)."""
        return dict(self._blocks)

    @property
    def connections(self) -> tuple[Connection, ...]:
        """The connections, in the order they were made."""
        return tuple(self._connections)

    def add(self, name: str, block: Block, *, watch: bool = True) -> Block:
        """Add ``block`` under ``name`` (letters, digits, ``_``, ``-``; no dots); return it.

        A learning controller is watched with
        :func:`~nnpid_cosim.diagram.watch.weight_check` after each of its steps (a diverging
        learner stops the run with :class:`DivergenceError`); ``watch=False`` turns that off
        for this block (:mod:`nnpid_cosim.diagram.watch`).
        """
        if not isinstance(watch, bool):
            raise TypeError(f"add({name!r}, ..., watch=...) must be True or False, got {watch!r}")
        if not isinstance(name, str) or not _BLOCK_NAME.match(name):
            raise ValueError(
                f"block name {name!r} is not valid: use letters, digits, '_' and '-', "
                "starting with a letter or '_' (no dots: 'block.port' names a port)"
            )
        if name in self._blocks:
            raise ValueError(f"the diagram already has a block named {name!r}")
        if not isinstance(block, Block):
            raise TypeError(
                f"block {name!r} must be an instance of nnpid_cosim.blocks.Block, "
                f"got {type(block).__name__}"
            )
        for other, existing in self._blocks.items():
            if existing is block:
                raise ValueError(
                    f"this {type(block).__name__} instance is already in the diagram as "
                    f"{other!r}; a block holds state, create a second instance"
                )
        self._blocks[name] = block
        if not watch:
            self._watches.setdefault(name, []).append(UNWATCHED)
        return block

    def connect(self, source: str, *destinations: str) -> None:
        """Wire the output ``"block.port"`` ``source`` to one or more inputs ``"block.port"``.

        ``"block.port[i]"`` wires the element i (1-based, as the result's columns) of a
        vector output: ``connect("arm.q[2]", "x.u")`` drives a width-1 input with the second
        joint angle (Simulink's Selector on the line). Names are checked by :meth:`check`
        (run calls it), so blocks may be added later.
        """
        if not destinations:
            raise ValueError(f"connect({source!r}) needs at least one destination 'block.port'")
        sb, sp = _split_endpoint(source, "the source")
        sp, element = split_element(sp)
        if element is not None and element < 1:
            raise ValueError(f"the source {source!r}: elements are 1-based ({sp}[1] is the first)")
        for dst in destinations:
            db, dp = _split_endpoint(dst, "the destination")
            self._connections.append(Connection(sb, sp, db, dp, element))

    def watch(self, name: str, check: WatchCheck) -> None:
        """Check block ``name`` after each of its steps with ``check(block) -> str | None``.

        A check returns None while the block is sound and a message otherwise (for example
        "weights diverged: max |w| = 3e12"); the run then stops with
        :class:`DivergenceError` naming the block, the message and the time, with the partial
        result. The block's name is checked by :meth:`check`.
        """
        if not callable(check):
            raise TypeError(f"watch({name!r}, ...) needs a callable check, got {check!r}")
        self._watches.setdefault(name, []).append(check)

    # -- checking ------------------------------------------------------------------------

    def check(self, t_end: float | None = None) -> None:
        """Raise :class:`DiagramError` listing every problem of the diagram (None if sound).

        With ``t_end`` also check that ``t_end - t0`` is a positive whole number of steps.
        """
        self._compile(t_end)

    def order(self) -> list[str]:
        """Block names in execution order (topological on direct-feedthrough edges)."""
        return [e.name for e in self._compile(None).entries]

    def flat(self) -> tuple[dict[str, Block], list[Connection], dict[str, list[WatchCheck]]]:
        """The blocks, connections and watches with every Subsystem replaced by its inner
        blocks (named ``"sub.g"``): what the master checks and runs."""
        blocks, connections, watches, _ = flatten(self._blocks, self._connections, self._watches)
        return blocks, connections, with_default_watches(blocks, watches)

    def _compile(self, t_end: float | None) -> _Plan:
        blocks, connections, watches, problems = flatten(
            self._blocks, self._connections, self._watches
        )
        watches = with_default_watches(blocks, watches)
        return compile_plan(blocks, connections, watches, self.step, self.t0, t_end, problems)

    # -- linearising ---------------------------------------------------------------------

    def linearize(
        self,
        inputs: Sequence[str],
        outputs: Sequence[str],
        at: float | Mapping[str, Sequence[float]] | None = None,
    ):  # -> control.StateSpace
        """The diagram linearised at an operating point: a discrete ``control.StateSpace``
        (dt = the step) from perturbations at the input ports ``inputs`` to the output
        signals ``outputs``, around the states of ``at`` (a time t of a run, a mapping
        ``{block: state}``, or None for the initial state). Exact and CasADi Jacobians where
        a block has them, finite differences otherwise; ``sys.jacobians`` says which. See
        :func:`nnpid_cosim.diagram.linearize.linearize`."""
        from .linearize import linearize

        return linearize(self, inputs, outputs, at)

    # -- saving --------------------------------------------------------------------------

    def to_toml(
        self,
        path: str | Path,
        *,
        t_end: float = DURATION,
        record: Sequence[str] | None = None,
        description: str = "",
    ) -> Path:
        """Write the diagram as a diagram file (TOML) that loads back to the same diagram.

        File paths (an FMUBlock's FMU) are written relative to the file's folder, which is
        where the loader resolves them, so the file loads from any working directory and
        travels with its FMUs.

        Parameters
        ----------
        path : str or Path
            The file to write.
        t_end : float
            ``[run] t_end`` of the file (s); default :data:`nnpid_cosim.constants.DURATION`.
        record : sequence of str, optional
            ``[run] record`` of the file.
        description : str
            The file's description.

        Raises
        ------
        nnpid_cosim.files.diagram_toml.DiagramSaveError
            Naming each block that cannot be written (an unregistered class of your own:
            register it with ``nnpid_cosim.files.diagram_file.register_block``).
        """
        from nnpid_cosim.files.diagram_toml import diagram_to_toml

        path = Path(path)
        text = diagram_to_toml(
            self, t_end=t_end, record=None if record is None else list(record),
            description=description, base=path.parent,
        )  # fmt: skip
        path.write_text(text, encoding="utf-8")
        return path

    def to_ssp(self, path: str | Path, *, t_end: float | None = None) -> Path:
        """Write the diagram (FMUBlocks and Constants) as an SSP 1.0 archive, validated
        against the SSP 1.0 schema; see :func:`nnpid_cosim.diagram.ssp.to_ssp`."""
        from .ssp import to_ssp

        return to_ssp(self, path, t_end=t_end)

    @classmethod
    def from_ssp(
        cls, path: str | Path, *, step: float | None = None, limits: ExtractionLimits | None = None
    ) -> Diagram:
        """A diagram of the FMUs and constants of an SSP 1.0 archive (``limits``: its
        extraction limits); see :func:`nnpid_cosim.diagram.ssp.from_ssp`."""
        from .ssp import from_ssp

        return from_ssp(path, step=step, limits=limits)

    def close(self) -> None:
        """Remove the temporary files the diagram owns (the FMUs of an imported SSP, in a
        temporary folder); idempotent. They are removed at exit or collection otherwise."""
        for cleanup in self._finalizers:
            cleanup()

    # -- pictures ------------------------------------------------------------------------

    def draw(self, path: str | Path, *, title: str | None = None) -> Path:
        """Write a picture of the diagram (``.svg``, ``.png``, ``.pdf`` laid out by Graphviz's
        ``dot``, or the ``.dot`` text); see :func:`nnpid_cosim.diagram.draw.draw`."""
        from .draw import draw

        return draw(self, path, title)

    def to_dot(self, *, title: str | None = None) -> str:
        """The Graphviz DOT text of the picture (no Graphviz program needed)."""
        from .draw import to_dot

        return to_dot(self, title)

    def _repr_svg_(self) -> str | None:
        """The picture in a notebook (Jupyter's rich display): the SVG laid out by
        Graphviz's ``dot``; None without ``dot``, so the notebook shows the text of
        :meth:`__repr__` (the blocks and the wires) instead."""
        from .draw import svg_text

        return svg_text(self)

    def __repr__(self) -> str:
        head = (
            f"Diagram(step={self.step:g}, t0={self.t0:g}; {len(self._blocks)} blocks, "
            f"{len(self._connections)} connections)"
        )
        if not self._blocks:
            return head
        lines = [head, "  blocks:"]
        lines += [f"    {n}: {b!r}" for n, b in self._blocks.items()]
        if self._connections:
            lines.append("  connections:")
            lines += [f"    {c}" for c in self._connections]
        return "\n".join(lines)

    # -- running -------------------------------------------------------------------------

    def run(
        self,
        t_end: float,
        *,
        record: Sequence[str] | None = None,
        mode: str = "auto",
        compile: str = "modular",
    ) -> SimulationResult:
        """Check the diagram, then simulate from ``t0`` to ``t_end`` (s).

        Parameters
        ----------
        t_end : float
            End time (s); ``t_end - t0`` must be a whole number of steps.
        record : sequence of str, optional
            ``"block.port"`` names to keep in the result (default: every output port), and
            logged signals ``"block.signal"`` of a block's ``log_ports`` (the arm's currents
            and motor torques, a learning controller's gains; recorded only when named here),
            and a subsystem's output ports by their outer names (``"ctl.u"`` for the inner
            output it shows; the result's column is called ``"ctl.u"``).
            All signals are held in memory during the run (8 bytes per element per sample).
        mode : {"auto", "normal", "accelerated"}
            ``"auto"`` (default): ``"accelerated"`` when it can run the diagram (every block
            has a symbolic form, every logged signal in ``record`` too, a C compiler is
            there), else ``"normal"`` with one :class:`NotAcceleratedWarning` naming why (the
            blocks). ``"normal"``: the Python master calls every block at every sample.
            ``"accelerated"``: the whole diagram's master step is fused into one CasADi
            function and the horizon runs as one compiled C loop (the same semantics, checks
            and result; every block needs a symbolic form, else :class:`AccelerationError`
            refuses the run: it never falls back); see :mod:`nnpid_cosim.diagram.accelerate`.
        compile : {"modular", "inline"}
            How the accelerated loop is built: ``"modular"`` (default) calls the blocks' own
            compiled libraries (the arm's step, the laws) from a small fused step, compiled
            in well under a second; ``"inline"`` compiles their code into the fused source
            (seconds of gcc). Ignored in normal mode; see
            :mod:`nnpid_cosim.diagram.compiled_calls`.

        Returns
        -------
        SimulationResult
            Its ``mode`` attribute says which mode ran (``"normal"`` or ``"accelerated"``).

        Raises
        ------
        DiagramError
            The diagram is inconsistent, or (:class:`AccelerationError`) cannot run in
            accelerated mode (nothing was run).
        NonFiniteSignalError, SimulationError
            A block failed or received NaN/Inf; ``.result`` holds the partial result.
        """
        check_run_mode(mode)
        plan = self._compile(t_end)
        record, outer = self._resolve_record(plan, record)
        width = 1 + plan.n_signals + sum(p.width for _, _, p in plan.log_ports.values())
        n = check_run_size(float(t_end) - self.t0, self.step, width) - 1
        if mode == "auto":
            from .accelerate import resolve_auto

            mode = resolve_auto(plan, record, compile)
        try:
            if mode == "accelerated":
                from .accelerate import run_accelerated

                result = run_accelerated(plan, self.t0, self.step, n, record, compile)
            else:
                result = _Run(plan, self.t0, self.step, n, record).execute()
        except SimulationError as exc:
            if exc.result is not None:
                exc.result.mode = mode
                if outer:
                    exc.result = exc.result.renamed(outer)
            raise
        result.mode = mode
        return result.renamed(outer) if outer else result

    def _resolve_record(
        self, plan: _Plan, record: Sequence[str] | None
    ) -> tuple[list[str] | None, dict[str, str]]:
        """``record`` with a subsystem port's outer names replaced by the flat inner ones,
        checked (DiagramError for a name that is neither an output port nor a logged
        signal, or one signal named twice), and ``{inner: outer}`` to rename the result."""
        if record is None:
            return None, {}
        aliases = outport_aliases(self._blocks)
        flat = [aliases.get(r, r) for r in record]
        twice = [
            f"record: {r!r} shows {f!r}, which is also named; record it once"
            for r, f in zip(record, flat, strict=True) if r != f and flat.count(f) > 1
        ]  # fmt: skip
        if twice:
            raise DiagramError(twice)
        _check_record(plan, flat)
        return flat, {aliases[r]: r for r in record if r in aliases}

    def apply(self, variant: Mapping[str, Any]) -> dict[str, Any]:
        """Change settings of blocks: ``{"block.setting": value}`` (``{"ctl.seed": 105,
        "arm.payload": 1.5}``); returns the variant that undoes it (``d.apply(undo)``).

        What a variant may change (numbers, not the structure) is listed in
        :mod:`nnpid_cosim.diagram.variants`; anything else is refused with a
        :class:`DiagramError` naming the block, the setting and what it accepts.
        """
        from .variants import apply_variant

        blocks, _, _ = self.flat()
        return apply_variant(blocks, variant)

    def run_batch(
        self,
        t_end: float,
        variants: Sequence[Mapping[str, Any]],
        *,
        record: Sequence[str] | None = None,
        mode: str = "auto",
        compile: str = "modular",
        jobs: int = 1,
    ) -> list[SimulationResult | SimulationError]:
        """Run variants of this diagram; the results in the order of ``variants``.

        Result ``i`` equals ``d.apply(variants[i])`` then ``d.run(t_end, record=record,
        mode=mode)`` bit for bit; the blocks' settings are as before afterwards (their state
        is the last run's). A run that fails gives its :class:`SimulationError` (with the
        partial result in ``.result``) in its place instead of raising.

        Parameters
        ----------
        t_end : float
            End time (s) of every run.
        variants : sequence of dict
            ``{"block.setting": value}`` each (see :meth:`apply`); ``{}`` runs the diagram
            as it is.
        record, compile
            As for :meth:`run`.
        mode : {"auto", "accelerated", "normal"}
            ``"accelerated"``: the runs that share a structure go through one call of its
            compiled loop (:mod:`nnpid_cosim.diagram.batch`); ``"normal"``: one
            Python-master run after the other; ``"auto"`` (default): as for :meth:`run`.
        jobs : int
            Threads that share the compiled runs (>= 1; the C releases the GIL).
        """
        from .batch import run_batch_accelerated, run_batch_normal
        from .variants import check_variants

        check_run_mode(mode)
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
        blocks, _, _ = self.flat()
        checked = check_variants(blocks, variants)
        plan = self._compile(t_end)
        record, outer = self._resolve_record(plan, record)
        width = 1 + plan.n_signals + sum(p.width for _, _, p in plan.log_ports.values())
        n = check_run_size(float(t_end) - self.t0, self.step, width) - 1
        if mode == "auto":
            from .accelerate import resolve_auto

            mode = resolve_auto(plan, record, compile)
        if mode == "normal":
            items = run_batch_normal(
                lambda: _Run(plan, self.t0, self.step, n, record).execute(), blocks, checked
            )
        else:
            items = run_batch_accelerated(
                plan, blocks, self.t0, self.step, n, record, checked, compile, jobs
            )
        for item in items:
            result = item.result if isinstance(item, SimulationError) else item
            if result is not None:
                result.mode = mode
        if not outer:
            return items
        for item in items:
            if isinstance(item, SimulationError) and item.result is not None:
                item.result = item.result.renamed(outer)
        return [i if isinstance(i, SimulationError) else i.renamed(outer) for i in items]


def _check_record(plan, record: Sequence[str] | None) -> None:
    """Refuse names in ``record`` that are neither an output port nor a logged signal."""
    if record is None:
        return
    unknown = [r for r in record if r not in plan.columns and r not in plan.log_ports]
    logged = f"; logged signals: {', '.join(plan.log_ports)}" if plan.log_ports else ""
    if unknown:
        raise DiagramError(
            [
                f"record: no output port or logged signal {r!r}; output ports: "
                + ", ".join(plan.columns)
                + logged
                for r in unknown
            ]
        )
