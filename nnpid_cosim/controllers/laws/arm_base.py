"""The MIMO law contract: one CasADi function of the whole arm, not four joint copies.

The per-joint laws (:mod:`.base`) write one joint and apply it four times. The model-based
baselines (computed torque, LQR with integral action) need the whole arm's state at once, so
their step is written directly for all four joints, as one SX function with the same
signature as every other law,

.. math::

    (x_{k+1},\\ u_k,\\ d_k) = f(x_k,\\ r_k,\\ y_k,\\ p),

so that the blocks, the compiled runner, the accelerated mode and the controller FMU use it
unchanged. :class:`ArmLawSpec` carries the same fields as
:class:`~.base.JointLawSpec` (state layout, parameters, diagnostics, cache key); its
``step`` receives the state as 4-vectors (``(1,)`` blocks as scalars), the parameters by
name (per-joint ones as 4-vectors) and returns 4-vectors.

:func:`velocity_estimate` is the velocity both baselines use: the backward-Euler dirty
derivative of the measured angles,

.. math::

    \\hat{\\dot q}_k = \\frac{T_f\\,\\hat{\\dot q}_{k-1} + (y_k - y_{k-1})}{T_f + T_s},
    \\qquad \\hat{\\dot q}_0 = 0,

the discretisation of :math:`s/(T_f s + 1)` (a first-order low-pass of time constant
:math:`T_f` on the difference quotient; :math:`T_f = 0` is the plain difference).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from nnpid_cosim.plants.parameters import N_JOINTS

from .base import _Param

__all__ = ["ArmLawSpec", "build_arm_function", "velocity_estimate", "velocity_params"]

INF = float("inf")


@dataclass
class ArmLawSpec:
    """What a MIMO controller contributes to its law (see the module docstring).

    Attributes
    ----------
    name : str
        Function name (a C identifier).
    layout : list of (key, shape)
        The state dictionary's layout (from ``pack_state``).
    params : list of _Param
        Numeric settings (``per_joint`` ones are 4 entries of ``p``).
    diagnostics : list of str
        Per-joint diagnostic names; the law's entries are ``"name[1]"`` .. ``"name[4]"``.
    step : callable
        ``step(state, r, y, p) -> (new_state, u, diag)`` on SX column vectors.
    cache_key : tuple
        The structure of the function (equal keys give equal functions).
    symbols : {"SX", "MX"}
        The symbols ``step`` receives: SX (the default, one expression graph) or MX, for a
        step that calls functions SX cannot hold (the NMPC's QP solver).
    """

    name: str
    layout: list[tuple[str, tuple[int, ...]]]
    params: list[_Param]
    diagnostics: list[str]
    step: Callable
    cache_key: tuple = field(default=())
    shared: set[str] = field(default_factory=set)
    symbols: str = "SX"


def build_arm_function(spec: ArmLawSpec) -> ca.Function:
    """The function ``(x, r, y, p) -> (x_next, u, diag)`` of a MIMO spec (SX, or MX when the
    spec asks for it)."""
    if spec.symbols not in ("SX", "MX"):
        raise ValueError(f"{spec.name}: symbols must be 'SX' or 'MX', got {spec.symbols!r}")
    sym: Any = ca.SX if spec.symbols == "SX" else ca.MX
    sizes = [int(np.prod(s)) for _, s in spec.layout]
    x = sym.sym("x", sum(sizes))
    state, i = {}, 0
    for (key, _), size in zip(spec.layout, sizes, strict=True):
        state[key] = x[i] if size == 1 else x[i : i + size]
        i += size
    n_p = sum(N_JOINTS if q.per_joint else 1 for q in spec.params)
    p = sym.sym("p", n_p)
    params, i = {}, 0
    for q in spec.params:
        width = N_JOINTS if q.per_joint else 1
        params[q.name] = p[i : i + width] if q.per_joint else p[i]
        i += width
    r, y = sym.sym("r", N_JOINTS), sym.sym("y", N_JOINTS)
    new, u, diag = spec.step(state, r, y, params)
    if set(new) != set(state):
        raise RuntimeError(f"{spec.name}: the step returned keys {sorted(new)}")
    x_next = ca.vertcat(*[ca.vec(sym(new[key])) for key, _ in spec.layout])
    d = ca.vertcat(*[sym(diag[name]) for name in spec.diagnostics])
    return ca.Function(
        spec.name, [x, r, y, p], [x_next, sym(u), d],
        ["x", "r", "y", "p"], ["x_next", "u", "diag"], {"cse": True} if sym is ca.SX else {},
    )  # fmt: skip


def velocity_params(ts: float, velocity_filter: float, u_max: float) -> list[_Param]:
    """The sample period, the velocity filter's time constant and the command limit."""
    return [
        _Param("ts", ts, "s", 0.0, INF, "control period Ts", lower_open=True),
        _Param("velocity_filter", velocity_filter, "s", 0.0, INF,
               "time constant T_f of the filtered-difference velocity estimate (0: none)"),
        _Param("u_max", u_max, "V", 0.0, INF, "command saturation", lower_open=True),
    ]  # fmt: skip


def velocity_estimate(state: dict, y, p: dict) -> tuple:
    """The filtered-difference velocity (rad/s) and the estimator's new memories.

    ``state`` holds ``y_prev`` (rad), ``qd_est`` (rad/s) and ``started`` (0 before the
    first sample: the estimate starts at 0, no difference kick). SX or MX, as ``y``.
    """
    sym = type(y)
    tf, ts = p["velocity_filter"], p["ts"]
    raw = y - state["y_prev"]
    qd = (tf * state["qd_est"] + raw) / (tf + ts)
    qd = ca.if_else(state["started"] > 0.0, qd, sym.zeros(N_JOINTS))
    return qd, {"y_prev": y, "qd_est": qd, "started": sym(1.0)}
