"""Symbolic (CasADi) forms of blocks: what the accelerated run mode fuses into one function.

A :class:`SymbolicStep` describes one block over one of its periods as CasADi expressions of
symbols the accelerated master supplies: the sample time ``t`` (s), the block's state ``x``,
its numeric parameters ``p`` and its inputs, plus an optional exogenous ``table`` (values
computed in Python before the loop, one row per sample: the draws of a noise block, the
samples of a reference that is a pure function of time). It mirrors the block contract:
``outputs(t, x, p, inputs, table)`` is the block's :meth:`~nnpid_cosim.blocks.Block.outputs`
(``inputs`` is None without direct feedthrough) and ``update(t, x, p, inputs, table)`` its
:meth:`~nnpid_cosim.blocks.Block.step` over the block's period, returning the next state and
a vector of per-step *monitor* values that :attr:`SymbolicStep.check` turns into the error
the block would have raised (the arm's Newton residual, a payload out of range).

Numbers that may change between runs (gains, constants, the plant's parameters) go into
``p``, a runtime input of the compiled loop; everything the expressions' *structure* depends
on goes into :attr:`SymbolicStep.key`. Equal keys must give equal expressions: the
accelerated master reuses a compiled loop for an equal key.

:func:`symbolic_form` gives the form of a block: the block's own ``symbolic_step(h)`` method
when it has one (the way to make a block of your own acceleratable), else the built-in form
of the library blocks listed in :data:`ACCELERATED_BLOCKS`, else, for a source (no inputs,
no ``step``), its samples tabulated by calling its ``outputs`` before the loop. Blocks whose
class overrides a method of a listed class are not taken for it.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..blocks.base import Block
from ..blocks.symbolic_step import StepFailure, SymbolicStep
from ..element_names import element_base
from .symbolic_util import _reached, _select, _time_threshold

__all__ = [
    "ACCELERATED_BLOCKS",
    "StepFailure",
    "SymbolicStep",
    "has_symbolic_form",
    "symbolic_form",
]

# SymbolicStep (and StepFailure, Outputs) live with the block contract, in
# nnpid_cosim.blocks.symbolic_step: a block's own symbolic_step() returns one.


def _constant(block, h: float) -> SymbolicStep:
    w = block.value.size
    return SymbolicStep(("Constant", w), np.zeros(0), block.value.copy(),
                        lambda t, x, p, ins, tab: {"y": p})  # fmt: skip


def _step(block, h: float) -> SymbolicStep:
    w = block.initial.size
    p = np.concatenate([[_time_threshold(block.time)], block.initial, block.final])

    def outputs(t, x, p, ins, tab):
        return {"y": _select(t >= p[0], p[1 + w : 1 + 2 * w], p[1 : 1 + w])}

    return SymbolicStep(("Step", w), np.zeros(0), p, outputs)


def _pulse(block, h: float) -> SymbolicStep:
    w = block.amplitude.size
    periodic = block.period is not None
    p = np.concatenate(
        [[block.start, block.duration, block.period or 0.0], block.amplitude, block.baseline]
    )

    def outputs(t, x, p, ins, tab):
        from ..blocks._util import TIME_TOLERANCE

        start, duration, period = p[0], p[1], p[2]
        begin = start
        if periodic:
            tol = TIME_TOLERANCE * ca.fmax(1.0, ca.fabs(t))
            begin = start + ca.floor((t - start + tol) / period) * period
        on = ca.logic_and(_reached(t, start), ca.logic_not(_reached(t, begin + duration)))
        return {"y": _select(on, p[3 : 3 + w], p[3 + w : 3 + 2 * w])}

    return SymbolicStep(("Pulse", w, periodic), np.zeros(0), p, outputs)


def _gain(block, h: float) -> SymbolicStep:
    K = np.asarray(block.k, dtype=float)
    m = block.input_ports["u"].width
    if block._matrix:
        rows, cols = K.shape

        def outputs(t, x, p, ins, tab):
            return {"y": ca.mtimes(ca.reshape(p, rows, cols), ins["u"])}

        return SymbolicStep(("Gain", "matrix", rows, cols), np.zeros(0), K.ravel(order="F"),
                            outputs)  # fmt: skip
    scalar = K.ndim == 0

    def outputs(t, x, p, ins, tab):  # noqa: F811 - one of the two forms
        return {"y": (p[0] if scalar else p) * ins["u"]}

    return SymbolicStep(("Gain", "scalar" if scalar else "elementwise", m), np.zeros(0),
                        K.reshape(-1), outputs)  # fmt: skip


def _sum(block, h: float) -> SymbolicStep:
    names, signs = block._names, block.signs

    def outputs(t, x, p, ins, tab):
        y = 0.0
        for name, s in zip(names, signs, strict=True):
            y = y + ins[name] if s > 0 else y - ins[name]
        return {"y": y}

    w = block.output_ports["y"].width
    return SymbolicStep(("Sum", signs, w), np.zeros(0), np.zeros(0), outputs)


def _saturation(block, h: float) -> SymbolicStep:
    w = block.lower.size

    def outputs(t, x, p, ins, tab):
        return {"y": ca.fmin(ca.fmax(ins["u"], p[:w]), p[w:])}

    return SymbolicStep(("Saturation", w), np.zeros(0), np.concatenate([block.lower, block.upper]),
                        outputs)  # fmt: skip


def _unit_delay(block, h: float) -> SymbolicStep:
    n = block.initial.size
    return SymbolicStep(
        ("UnitDelay", n), np.array(block.get_state(), dtype=float), np.zeros(0),
        outputs=lambda t, x, p, ins, tab: {"y": x},
        update=lambda t, x, p, ins, tab: (ins["u"], None),
        set_state=block.set_state,
    )  # fmt: skip


def _linear_plant(block, h: float) -> SymbolicStep:
    Ad, Bd = block.discretized(h)
    C, D = block._C, block._D
    n, m, q = Ad.shape[0], Bd.shape[1], C.shape[0]
    feedthrough = bool(block.direct_feedthrough)
    mats = [Ad, Bd, C, D]
    shapes = [M.shape for M in mats]
    p = np.concatenate([M.ravel(order="F") for M in mats])

    def unpack(p):
        out, i = [], 0
        for r, c in shapes:
            out.append(ca.reshape(p[i : i + r * c], r, c))
            i += r * c
        return out

    # the named input and output groups (LinearPlant.input_groups; one "u" and "y" if none)
    in_groups = tuple(getattr(block, "input_groups", [("u", m)]))
    out_groups = tuple(getattr(block, "output_groups", [("y", q)]))

    def u_of(ins):
        return ins[in_groups[0][0]] if len(in_groups) == 1 else ca.vertcat(
            *[ins[g] for g, _ in in_groups])  # fmt: skip

    def outputs(t, x, p, ins, tab):
        _, _, Cs, Ds = unpack(p)
        y = ca.mtimes(Cs, x)
        if feedthrough:
            y = y + ca.mtimes(Ds, u_of(ins))
        out, i = {}, 0
        for g, w in out_groups:
            out[g] = y if len(out_groups) == 1 else y[i : i + w]
            i += w
        out["x"] = x
        return out

    def update(t, x, p, ins, tab):
        As, Bs, _, _ = unpack(p)
        return ca.mtimes(As, x) + ca.mtimes(Bs, u_of(ins)), None

    key = ("LinearPlant", n, m, q, feedthrough, in_groups, out_groups)
    return SymbolicStep(key, block.get_state(), p, outputs, update,
                        set_state=block.set_state)  # fmt: skip


def _arm(block, h: float, inline: bool = False) -> SymbolicStep:
    from nnpid_cosim.plants import ArmPlant
    from nnpid_cosim.plants.parameters import PARAMETER_NAMES, PARAMETER_TABLE
    from nnpid_cosim.plants.plant import NewtonConvergenceError, NonFiniteInputError

    from ..blocks.base import BlockError
    from .compiled_calls import arm_substep_call

    step = block.h if block.h is not None else h
    if block.h is not None and not math.isclose(h, block.h, rel_tol=1e-12):
        block.plant(h)  # raises the block's own error for the mismatch
    substeps, newton = int(block.substeps), int(block.newton_iterations)
    call = arm_substep_call(block.scheme, newton, inline)
    sub = call.function
    tolerance = inspect.signature(ArmPlant).parameters["newton_tolerance"].default
    i_payload = PARAMETER_NAMES.index("payload")
    n_par = len(PARAMETER_NAMES)
    payload_input = bool(block.payload_input)
    params = block.params.replace(payload=block.payload)
    p = np.concatenate([params.to_vector(), [step / substeps]])
    n_j = 4

    def update(t, x, p, ins, tab):
        par = p[:n_par]
        if payload_input:
            par = ca.vertcat(par[:i_payload], ins["payload"], par[i_payload + 1 :])
        xk, residuals = x, []
        for _ in range(substeps):
            xk, res = sub(xk, ins["u"], ins["tau_d"], par, p[n_par])
            residuals.append(res)
        return xk, ca.vertcat(*residuals)

    def log(t, x, p, ins, tab):
        from nnpid_cosim.plants.arm import shared_model

        k = shared_model().motor_constants(p[:n_par])[0]
        gear = p[PARAMETER_NAMES.index("gear_efficiency")] * p[PARAMETER_NAMES.index("gear_ratio")]
        return {"tau_m": gear * k * x[2 * n_j :]}

    spec = next(s for s in PARAMETER_TABLE if s.name == "payload")

    def check(monitor, inputs, ticks) -> StepFailure | None:
        residual = np.where(np.isnan(monitor), 0.0, monitor)  # max(0.0, nan) is 0.0
        worst = np.maximum(residual.max(axis=1, initial=0.0), 0.0)
        bad = worst > tolerance
        probe = np.hstack([inputs["x"], inputs["u"], inputs["tau_d"]])
        nonfinite = ~np.all(np.isfinite(probe), axis=1)
        failures: list[StepFailure] = []
        if payload_input:
            values = inputs["payload"][:, 0]
            out = ~np.array([spec.accepts(float(v)) for v in values])
            if out.any():
                j = int(np.argmax(out))
                failures.append((j, BlockError(
                    f"ArmPlantBlock input payload = {float(values[j])!r} kg at t = "
                    f"{inputs['t'][j]:.9g} s is out of range; accepted: {spec.range_text()} kg"
                )))  # fmt: skip
        if nonfinite.any():
            j = int(np.argmax(nonfinite))
            for name, lo, hi in (("x", 0, 12), ("u", 12, 16), ("tau_d", 16, 20)):
                value = probe[j, lo:hi]
                if not np.all(np.isfinite(value)):
                    failures.append(
                        (j, NonFiniteInputError(f"plant input {name} is not finite: {value}"))
                    )
                    break
        if bad.any():
            j = int(np.argmax(bad))
            failures.append((j, NewtonConvergenceError(
                f"the Radau step did not converge (Newton residual {worst[j]:.3g} rad/s > "
                f"{tolerance:g}); use more substeps or a shorter step than h = {step:g} s"
            )))  # fmt: skip
        return min(failures, key=lambda f: f[0]) if failures else None

    def set_state(x):
        block.set_state(x)

    return SymbolicStep(
        ("ArmPlantBlock", block.scheme, substeps, newton, payload_input),
        block.get_state(), p,
        outputs=lambda t, x, p, ins, tab: {"q": x[:n_j], "qd": x[n_j : 2 * n_j],
                                           "i": x[2 * n_j :]},
        update=update, log=log, check=check, set_state=set_state,
        extra={"state_from_outputs": True}, libraries=call.libraries,
    )  # fmt: skip


def _controller(block, h: float, inline: bool = False) -> SymbolicStep:
    from nnpid_cosim.controllers.laws import law_of, law_spec

    from .compiled_calls import law_call
    from .logging import log_interface

    law = law_of(block)
    spec_key = law_spec(block).cache_key
    compiled = law_call(block, law.function, inline)
    function = compiled.function
    memo: dict[int, Any] = {}

    def call(x, p, ins):
        key = id(ins)
        if key not in memo:
            memo[key] = (ins, function(x, ins["r"], ins["y"], p))
        return memo[key][1]

    names = list(law.diagnostics)
    interface = log_interface(block)
    groups: dict[str, list[int]] = {}
    if interface is not None:
        for i, n in enumerate(names):
            groups.setdefault(element_base(n), []).append(i)

    def log(t, x, p, ins, tab):
        d = call(x, p, ins)[2]
        return {g: ca.vertcat(*[d[i] for i in idx]) for g, idx in groups.items()}

    def set_state(x):
        block.state = block.unpack_state(np.asarray(x, dtype=float))

    arrays, offset = {}, 0
    for name, shape in block._layout():
        size = int(np.prod(shape))
        arrays[name] = (offset, offset + size)
        offset += size
    extra = {"function": function, "state_arrays": arrays}
    if getattr(block, "_runner", None) is not None:  # the compiled state vector itself
        x_in = block._x_in

        def fast_set_state(x):
            x_in[:] = x

        extra["fast_set_state"] = fast_set_state

    key = ("JointController", spec_key or ("function", id(function)), len(law.initial_state),
           len(law.parameter_values), function.name())  # fmt: skip
    return SymbolicStep(
        key, block.pack_state(), law.parameter_values,
        outputs=lambda t, x, p, ins, tab: {"u": call(x, p, ins)[1]},
        update=lambda t, x, p, ins, tab: (call(x, p, ins)[0], None),
        log=log if groups else None, set_state=set_state, extra=extra,
        libraries=compiled.libraries,
    )  # fmt: skip


def _noise(block, h: float) -> SymbolicStep:
    w = block.sigma.size
    seed, mean, sigma = block.seed, block.mean.copy(), block.sigma.copy()

    def table(times: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(seed)  # what initialize() does, then one draw per tick
        z = rng.standard_normal(w * len(times)).reshape(len(times), w)
        return mean + sigma * z

    def set_state(x):
        draws = int(x[0])  # the number of draws the run made (initialize + steps)
        rng = np.random.default_rng(seed)
        z = rng.standard_normal(w * draws).reshape(draws, w)
        block._rng = rng
        block._n = mean + sigma * z[-1]

    return SymbolicStep(
        ("MeasurementNoise", w), np.ones(1), np.zeros(0),
        outputs=lambda t, x, p, ins, tab: {"y": ins["u"] + tab},
        update=lambda t, x, p, ins, tab: (x + 1.0, None),  # counts the draws
        table_width=w, table=table, set_state=set_state,
    )  # fmt: skip


def _tabulated(block, h: float) -> SymbolicStep:
    """A source (no inputs, no step): its samples, computed by its own ``outputs``."""
    ports = [(name, port.width) for name, port in block.output_ports.items()]
    width = sum(w for _, w in ports)

    def table(times: np.ndarray) -> np.ndarray:
        out = np.empty((len(times), width))
        for j, t in enumerate(times.tolist()):
            values = block.outputs(t, None)
            i = 0
            for name, w in ports:
                out[j, i : i + w] = values[name]
                i += w
        return out

    def outputs(t, x, p, ins, tab):
        out, i = {}, 0
        for name, w in ports:
            out[name] = tab[i : i + w]
            i += w
        return out

    return SymbolicStep(("tabulated", tuple(ports)), np.zeros(0), np.zeros(0), outputs,
                        table_width=width, table=table)  # fmt: skip


def _library() -> list[tuple[type, Callable[[Any, float], SymbolicStep], tuple[str, ...]]]:
    """(class, form, the methods a subclass must not override) of the built-in forms."""
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers.base import JointController

    from ..blocks import (
        Constant,
        Gain,
        LinearPlant,
        MeasurementNoise,
        Pulse,
        Saturation,
        SensorDropout,
        Step,
        StuckActuator,
        Sum,
        UnitDelay,
    )
    from .symbolic_faults import _sensor_dropout, _stuck_actuator

    life = ("initialize", "outputs", "step")
    return [
        (Constant, _constant, life),
        (Step, _step, life),
        (Pulse, _pulse, (*life, "is_on")),
        (Gain, _gain, life),
        (Sum, _sum, life),
        (Saturation, _saturation, life),
        (UnitDelay, _unit_delay, life),
        (LinearPlant, _linear_plant, (*life, "discretized")),
        (MeasurementNoise, _noise, (*life, "_draw")),
        (StuckActuator, _stuck_actuator, (*life, "active")),
        (SensorDropout, _sensor_dropout, (*life, "active")),
        (ArmPlantBlock, _arm, (*life, "plant")),
        (JointController, _controller, life),
    ]


#: the classes with a built-in symbolic form (and the sources tabulated before the loop)
ACCELERATED_BLOCKS = (
    "Constant", "Step", "Pulse", "TorquePulse", "Gain", "Sum", "Saturation", "UnitDelay",
    "LinearPlant", "MeasurementNoise", "StuckActuator", "SensorDropout", "ArmPlantBlock",
    "the controllers with a ControlLaw (PID, NNPID, CKF-NNPID, NNPID-AC, computed torque, "
    "LQR-I; not NMPC)",
    "any source without inputs and without step (QuinticReference, SineReference, "
    "PayloadChange, ...: tabulated before the loop)",
    "Subsystems of these", "any block with a symbolic_step(h) method",
)  # fmt: skip


def _find_form(block: Block) -> Callable[[Any, float], SymbolicStep] | None:
    own = getattr(block, "symbolic_step", None)
    if callable(own):
        return lambda b, h: own(h)
    for cls, form, methods in _library():
        if isinstance(block, cls):
            if not all(getattr(type(block), m) is getattr(cls, m) for m in methods):
                break
            if cls.__name__ == "JointController":
                from nnpid_cosim.controllers.laws import law_spec

                try:  # a controller class of your own has a law only if law_spec knows it
                    law_spec(block)
                except TypeError:
                    return None
            return form
    if not block.input_ports and type(block).step is Block.step:
        return _tabulated
    return None


def has_symbolic_form(block: Block) -> bool:
    """Whether :func:`symbolic_form` accepts ``block``."""
    return _find_form(block) is not None


def symbolic_form(block: Block, h: float, *, inline: bool = False) -> SymbolicStep:
    """The :class:`SymbolicStep` of ``block`` stepped with period ``h`` (s), from its current
    (just initialised) state.

    ``inline=False`` (default): the arm's step and the controllers' laws are called in
    their own compiled libraries (:mod:`.compiled_calls`); ``inline=True``: their CasADi
    functions are part of the form, to be compiled with the fused step.

    Raises
    ------
    TypeError
        When the block has no symbolic form (see :data:`ACCELERATED_BLOCKS`).
    """
    form = _find_form(block)
    if form is None:
        raise TypeError(
            f"{type(block).__name__} has no symbolic form; accepted: "
            + ", ".join(ACCELERATED_BLOCKS)
        )
    if form in (_arm, _controller):
        return form(block, h, inline=inline)
    return form(block, h)
