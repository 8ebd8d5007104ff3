"""The block contract of the co-simulation master.

A block is a small object with named, vector-valued input and output ports, explicit
state, and the FMI 2.0 co-simulation life cycle:

1. ``initialize(t0)``: reset every state to its initial value at time ``t0`` (s);
2. ``outputs(t, inputs)``: return the output ports' values at time ``t``;
3. ``step(t, h, inputs)``: advance the internal state from ``t`` to ``t + h`` with the
   inputs held constant over the interval (zero-order hold);
4. ``terminate()``: free external resources (FMU instances, files). Called even when a
   run fails.

Direct feedthrough
    A block whose outputs at ``t`` depend on its inputs at ``t`` sets
    ``direct_feedthrough = True``; the master then calls ``outputs(t, inputs)`` with the
    current inputs, after every upstream block on a feedthrough path has produced its
    outputs (topological order, Gauss-Seidel). A block without direct feedthrough gets
    ``inputs=None`` in ``outputs`` and must compute its outputs from its state alone (a
    plant: ``q`` from the integrated state).

Sampled blocks
    A block with ``sample_period = T`` (s, an integer multiple of the master's step h)
    is called only on its ticks ``t0 + j*T``: ``outputs`` and then ``step(t, T, inputs)``.
    Between ticks the master holds the last outputs (zero-order hold) and does not call
    the block. ``sample_period = None`` means "every communication step". A learning
    controller therefore does its weight update once per tick and never inside an ODE
    right-hand side.

Purity
    ``outputs`` must not commit state: calling it twice at the same ``t`` with the same
    inputs returns the same values. A block that must do work in ``outputs`` (a
    controller computing its posterior weights) caches the pending state and commits it in
    ``step``.

Logged signals
    A block may declare internal signals as extra, optional output ports in
    :attr:`~Block.log_ports` and return their values at ``t`` from :meth:`~Block.log`
    (called after ``outputs``, on the block's ticks). They cannot be wired; the master asks
    for them only when a run records them (``Diagram.run(record=["arm.tau_m"])``), so a
    block pays nothing for them otherwise, and asking changes no other signal.

Accelerated form
    A block that can run in the accelerated mode (one compiled loop for the whole horizon,
    :mod:`nnpid_cosim.diagram.accelerate`) returns its period as CasADi expressions from
    :meth:`~Block.symbolic_step` (a :class:`~nnpid_cosim.blocks.symbolic_step.SymbolicStep`;
    the symbols and their semantics are described there). The form is inherited by a
    subclass unless the subclass overrides one of the methods the form reproduces
    (:attr:`~Block.symbolic_methods`); :meth:`~Block.has_symbolic_step` says whether a block
    has one. A source without inputs and without ``step`` needs none: the master tabulates
    its ``outputs`` before the loop.

Optional capabilities
    Besides the life cycle, the master reads these, declared here on :class:`Block` with
    their "not available" defaults (and overridden by the blocks that have them), and no
    others:

    - its state as one vector, ``get_state()`` / ``set_state(x)``: the
      :class:`HasState` protocol (``isinstance(block, HasState)``), as Block has no state
      of its own;
    - its diagnostics, :attr:`~Block.diagnostics` (``{name: float}``) with
      :attr:`~Block.diagnostic_names`, logged as grouped signals
      (:mod:`nnpid_cosim.blocks.log_signals`); None on Block;
    - port hints for the wiring checks: :meth:`~Block.port_hint` (what to say of an unknown
      port), :attr:`~Block.optional_inputs` with :attr:`~Block.unconnected_hint` (inputs
      that may stay unwired), :meth:`~Block.infer_widths` (widths taken from the wires),
      :attr:`~Block.constant_outputs` (outputs that never change);
    - :attr:`~Block.learning_block`: a learning controller, whose weights a watch checks;
    - for the linearisation (:mod:`nnpid_cosim.diagram.linearize`): its own Jacobians,
      :meth:`~Block.jacobians` with :meth:`~Block.has_jacobians`; the names of its state's
      entries, :meth:`~Block.state_names`; why it cannot be linearised,
      :meth:`~Block.linearization_refusal`; a controller's state dictionary packed as one
      vector, the :class:`PacksState` protocol (``pack_state()`` / ``unpack_state(x)`` and
      the ``state`` it sets);
    - settings a variant may change (:mod:`nnpid_cosim.diagram.variants`):
      :meth:`~Block.set_setting` with :meth:`~Block.takes_settings`,
      :meth:`~Block.get_setting` and :attr:`~Block.settings`.

Ports are :class:`Port` records with a width and a unit; values are 1-D float arrays of
that width (scalars are arrays of width 1). The master hands ``inputs`` as read-only views
of its record (they never change afterwards, so a block may keep them; copy before
modifying) and copies every returned output, so a block may return an internal array.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import numpy as np

from nnpid_cosim.errors import NnpidCosimError

if TYPE_CHECKING:
    from .symbolic_step import SymbolicStep

__all__ = ["INHERITED", "PORT_KINDS", "Port", "Block", "BlockError", "HasState", "PacksState"]

#: What a port's float values stand for (:attr:`Port.kind`).
PORT_KINDS = ("real", "integer", "boolean")

#: The unit of a port that takes its unit from the wire (a Sum, a Gain without units): an
#: inherited input has the unit of the output driving it, an inherited output the unit of
#: the block's inherited inputs (see :mod:`nnpid_cosim.diagram.units`).
INHERITED = ""


@dataclass(frozen=True)
class Port:
    """One input or output port of a block.

    Parameters
    ----------
    width : int
        Number of scalar signals carried (>= 1).
    unit : str
        SI unit of every element ("rad", "V", "N m"); "1" for dimensionless or undeclared
        (a "1" output may not drive an input with a physical unit; a "1" input takes any
        signal); :data:`INHERITED` (``""``) for a port that takes its unit from the wire.
    description : str
        What the signal is.
    kind : {"real", "integer", "boolean"}
        What the float values stand for: real numbers (the default), whole numbers
        (exact up to 2**53 in magnitude) or truth values (0.0 false, 1.0 true). Set by
        blocks whose other side is typed, such as an FMU's Integer and Boolean variables.
    """

    width: int = 1
    unit: str = "1"
    description: str = ""
    kind: str = "real"

    def __post_init__(self) -> None:
        if not isinstance(self.width, (int, np.integer)) or self.width < 1:
            raise ValueError(f"Port width must be an integer >= 1, got {self.width!r}")
        if self.kind not in PORT_KINDS:
            raise ValueError(f"Port kind must be one of {', '.join(PORT_KINDS)}, got {self.kind!r}")


@runtime_checkable
class HasState(Protocol):
    """A block whose state is one float vector it can give and take: ``get_state()``
    returns a copy, ``set_state(x)`` sets it (the linearisation and the accelerated mode's
    final state use them). Checked with ``isinstance(block, HasState)``."""

    def get_state(self) -> np.ndarray: ...

    def set_state(self, x: np.ndarray) -> None: ...


@runtime_checkable
class PacksState(Protocol):
    """A block whose state is a dictionary of float arrays (``state``, settable) that it
    packs into one vector and back: ``pack_state()`` returns the vector, ``unpack_state(x)``
    the dictionary (a controller; the linearisation reads and sets its state through
    them). Checked with ``isinstance(block, PacksState)``."""

    state: Mapping[str, np.ndarray]

    def pack_state(self) -> np.ndarray: ...

    def unpack_state(self, x: np.ndarray) -> Mapping[str, np.ndarray]: ...


class BlockError(NnpidCosimError, RuntimeError):
    """A block failed during a run; the message names the block, the port and the time."""


class Block:
    """Base class of every block of a diagram.

    Subclasses set :attr:`input_ports` and :attr:`output_ports` (``dict[str, Port]``),
    optionally :attr:`direct_feedthrough` and :attr:`sample_period`, and override
    :meth:`initialize`, :meth:`outputs` and :meth:`step`. See the module docstring for the
    contract the master relies on.

    Attributes
    ----------
    input_ports : Mapping[str, Port]
        Named inputs.
    output_ports : Mapping[str, Port]
        Named outputs.
    direct_feedthrough : bool
        Whether ``outputs(t, ...)`` reads the inputs at ``t``.
    feedthrough_outputs : frozenset of str or None
        With direct feedthrough, the output ports that depend on the inputs; None (the
        default) means all of them. When a loop closes only through the block's other
        outputs and none of these ports is wired, the master runs the block as one without
        feedthrough (``outputs(t, None)``, before its inputs are known) instead of refusing
        an algebraic loop.
    sample_period : float or None
        Sample period (s) of a discrete block, or None to run every communication step.
    log_ports : Mapping[str, Port]
        Internal signals the block can log (see :meth:`log`); empty by default.
    symbolic_methods : tuple of str
        The methods the class's :meth:`symbolic_step` reproduces: a subclass that overrides
        one of them does not inherit the form (empty, the default: the form is inherited
        whatever the subclass overrides).
    optional_inputs : frozenset of str
        Input ports that may stay unwired (an FMU's inputs with a start value); empty by
        default: every input must be wired.
    unconnected_hint : str or None
        Text the wiring check adds to its refusal of an unwired input (what to do about it).
    learning_block : bool
        Whether the block is a learning controller (its weights are what
        :func:`~nnpid_cosim.diagram.watch.weight_check` watches); False by default.
    settings : tuple of str
        The settings :meth:`set_setting` takes, by name (read only when the class overrides
        :meth:`set_setting`); empty by default.
    """

    input_ports: Mapping[str, Port] = {}
    output_ports: Mapping[str, Port] = {}
    log_ports: Mapping[str, Port] = {}
    direct_feedthrough: bool = False
    feedthrough_outputs: frozenset[str] | None = None
    sample_period: float | None = None
    symbolic_methods: tuple[str, ...] = ()
    optional_inputs: frozenset[str] = frozenset()
    unconnected_hint: str | None = None
    learning_block: bool = False
    settings: tuple[str, ...] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Record how each instance was made (its class and constructor arguments), so that
        ``Diagram.to_toml`` can write it back; nothing else reads it."""
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is None or getattr(init, "_records_call", False):
            return

        @functools.wraps(init)
        def __init__(self: Block, *args: Any, **kw: Any) -> None:  # noqa: N807
            if "_construction" not in self.__dict__:  # the outermost constructor only
                self.__dict__["_construction"] = (type(self), args, dict(kw))
            init(self, *args, **kw)

        __init__._records_call = True  # type: ignore[attr-defined]
        cls.__init__ = __init__  # type: ignore[method-assign]

    @property
    def construction(self) -> tuple[type, tuple, dict] | None:
        """``(class, args, kwargs)`` of the constructor call that made this block, or None."""
        return self.__dict__.get("_construction")

    def initialize(self, t0: float) -> None:
        """Reset the block's state for a run that starts at ``t0`` (s)."""

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        """Return ``{port: value}`` for every output port at time ``t`` (s)."""
        raise NotImplementedError(f"{type(self).__name__} does not implement outputs()")

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        """Advance the state from ``t`` to ``t + h`` (s) with ``inputs`` held constant."""

    def log(self, t: float) -> Mapping[str, np.ndarray]:
        """Return ``{name: value}`` for every entry of :attr:`log_ports` at time ``t`` (s).

        Called after :meth:`outputs` at ``t`` and only when a run records one of them; must
        not change the block's state.
        """
        raise NotImplementedError(f"{type(self).__name__} declares log_ports but no log()")

    def terminate(self) -> None:
        """Release external resources; called once after a run, also after a failure."""

    # -- optional capabilities: what the master reads when a block declares it -------------
    @property
    def constant_outputs(self) -> bool:
        """Whether the outputs are the same at every sample of a run (a Constant): the
        master then calls :meth:`outputs` at ``t0`` only. False by default."""
        return False

    def port_hint(self, role: str, port: str) -> str | None:
        """What to add to the refusal of an unknown ``port`` (``role`` ``"input"`` or
        ``"output"``): a close name, how to declare it. None (the default): nothing."""
        return None

    def infer_widths(self, widths: Mapping[str, int]) -> bool:
        """Take the port widths from the wires: ``widths`` maps input ports to the widths
        of their drivers; return True when the block changed its ports (the master repeats
        until no block does). The default keeps the declared widths (False)."""
        return False

    @property
    def diagnostic_names(self) -> tuple[str, ...] | None:
        """Names of :attr:`diagnostics` (``"kp[1]"`` .. ``"kd[4]"``, ...), grouped by the
        master into logged signals (``"kp"`` of width 4); None (the default): none."""
        return None

    @property
    def diagnostics(self) -> Mapping[str, float] | None:
        """``{name: value}`` of the most recent sample, by :attr:`diagnostic_names`; None
        (the default): the block has no diagnostics."""
        return None

    def state_names(self) -> list[str] | None:
        """The names of the entries of the state vector (``"q[1]"`` .. ``"i[4]"``), used by
        the linearisation to name the states; None (the default): ``x[1]``, ``x[2]``, ..."""
        return None

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, method)`` of one step ``h`` (s) at time ``t`` (s), the current state
        and ``inputs``: the block's own linearisation (``method`` names how it was made).

        Raises
        ------
        NotImplementedError
            Here, in the base class: the linearisation uses finite differences on the
            block's state unless its class overrides this (see :meth:`has_jacobians`).
        """
        raise NotImplementedError(f"{type(self).__name__} has no Jacobians of its own")

    def has_jacobians(self) -> bool:
        """Whether the class overrides :meth:`jacobians` (False on Block)."""
        return type(self).jacobians is not Block.jacobians

    def linearization_refusal(self) -> str | None:
        """Why ``Diagram.linearize`` cannot linearise this block (an FMU for Co-Simulation),
        as the end of a sentence naming the block; None (the default): it can."""
        return None

    def set_setting(self, name: str, value: Any) -> None:
        """Change the setting ``name`` to ``value`` (a variant of a diagram,
        :mod:`nnpid_cosim.diagram.variants`); raise ValueError for a value it refuses.

        A block of your own overrides this (and lists its settings in :attr:`settings`) to
        take part in variants; the library's blocks (controllers, the arm, Constant,
        MeasurementNoise) have their settings handled by the variants module.

        Raises
        ------
        NotImplementedError
            Here, in the base class (see :meth:`takes_settings`).
        """
        raise NotImplementedError(f"{type(self).__name__} has no set_setting()")

    def takes_settings(self) -> bool:
        """Whether the class overrides :meth:`set_setting` (False on Block)."""
        return type(self).set_setting is not Block.set_setting

    def get_setting(self, name: str) -> Any:
        """The value of the setting ``name`` now (what undoes a change of it by
        :meth:`set_setting`); by default the attribute of that name (arrays copied)."""
        value = getattr(self, name)
        return value.copy() if isinstance(value, np.ndarray) else value

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The block over one period ``h`` (s) as CasADi expressions, from its current (just
        initialised) state, for the accelerated mode.

        ``inline=False``: functions that have a compiled library of their own (the arm's
        substep, a controller's law) are called in it; ``inline=True``: their CasADi
        functions are part of the form. A block of your own may leave ``inline`` out of its
        signature (``symbolic_step(self, h)``); it is then called with ``h`` alone.

        Raises
        ------
        NotImplementedError
            Here, in the base class: a block has no symbolic form unless its class defines
            one (see :meth:`has_symbolic_step`).
        """
        raise NotImplementedError(f"{type(self).__name__} has no symbolic form")

    @classmethod
    def defines_symbolic_step(cls) -> bool:
        """Whether the class has a symbolic form: a class below :class:`Block` defines
        :meth:`symbolic_step`, and the class overrides none of that class's
        :attr:`symbolic_methods`."""
        owner = cast("type[Block]", next(c for c in cls.__mro__ if "symbolic_step" in c.__dict__))
        if owner is Block:
            return False
        return all(getattr(cls, m) is getattr(owner, m) for m in owner.symbolic_methods)

    def has_symbolic_step(self) -> bool:
        """Whether :meth:`symbolic_step` gives this block's form (by default
        :meth:`defines_symbolic_step` of its class; a block may refuse more)."""
        return type(self).defines_symbolic_step()

    def __repr__(self) -> str:
        ins = ", ".join(f"{k}[{p.width}]" for k, p in self.input_ports.items())
        outs = ", ".join(f"{k}[{p.width}]" for k, p in self.output_ports.items())
        return f"{type(self).__name__}(in: {ins or '-'}; out: {outs or '-'})"
