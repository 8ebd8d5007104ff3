"""The control-law contract: :class:`ControlLaw` and the per-joint-to-arm wrapper.

A control law is one sample step of a controller as a CasADi function of dense column
vectors, for all 4 joints:

.. math::

    (x_{k+1},\\ u_k,\\ d_k) = f(x_k,\\ r_k,\\ y_k,\\ p)

with the state ``x`` in the layout of
:meth:`~nnpid_cosim.controllers.base.JointController.pack_state`, references and measurements
``r``, ``y`` (rad, 4 each), the numeric settings ``p`` (:attr:`ControlLaw.parameters`), the
saturated commands ``u`` (V) and the diagnostics ``d`` (:attr:`ControlLaw.diagnostics`). The
law is written once for one joint (an SX function, see :mod:`.symbolic`, with common
subexpressions merged: the cubature points share most of their hidden activations) and applied
to the 4 joints by an MX wrapper that is not expanded: 4 calls of one generated C function.

Structural options (the cubature rule, the activation, the innovation form, the Kd
projection, ...) select the function; numeric settings are entries of ``p``, so a sweep over
them does not regenerate or recompile anything.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import casadi as ca
import numpy as np

from nnpid_cosim.constants import N_JOINTS
from nnpid_cosim.errors import accepted_text

__all__ = ["ControlLaw", "LawParameter", "LawState", "JointLawSpec", "build_function"]


@dataclass(frozen=True)
class LawParameter:
    """One entry of the parameter vector ``p`` of a :class:`ControlLaw`.

    Attributes
    ----------
    name : str
        ``"kappa"`` for a setting shared by the joints, ``"kp[1]"`` .. ``"kp[4]"`` for a
        per-joint one (1-based, like the FMU's variables).
    value : float
        The value of the controller the law was made from.
    unit : str
        Unit of the value ("1" for dimensionless).
    lower, upper : float
        Accepted range (``inf`` when unbounded); inclusive unless ``lower_open`` or
        ``upper_open``.
    description : str
        What it is.
    lower_open, upper_open : bool
        Whether the bound itself is excluded (``ts > 0``, ``0 < guard_eps < 1``).
    """

    name: str
    value: float
    unit: str
    lower: float
    upper: float
    description: str
    lower_open: bool = False
    upper_open: bool = False

    def accepts(self, value: float) -> bool:
        """Whether ``value`` is inside the accepted range."""
        above = value > self.lower if self.lower_open else value >= self.lower
        below = value < self.upper if self.upper_open else value <= self.upper
        return bool(above and below)

    def range_text(self) -> str:
        """The range as text, e.g. ``(0, inf)`` or ``[0, 2)``."""
        left = "(" if self.lower_open or self.lower == -np.inf else "["
        right = ")" if self.upper_open or self.upper == np.inf else "]"
        return f"{left}{self.lower:g}, {self.upper:g}{right}"


@dataclass(frozen=True)
class LawState:
    """One named block of the state vector ``x`` of a :class:`ControlLaw`.

    Attributes
    ----------
    name : str
        Key of the controller's state dictionary (``"w"``, ``"S"``, ``"z"``, ...).
    shape : tuple of int
        Shape in the state dictionary (``(4, 6)`` for the weights); the block holds
        ``prod(shape)`` consecutive entries of ``x`` in row-major order.
    unit : str
        Unit of its entries.
    description : str
        What it is.
    """

    name: str
    shape: tuple[int, ...]
    unit: str
    description: str

    @property
    def size(self) -> int:
        """Number of entries of ``x`` the block occupies."""
        return int(np.prod(self.shape))


@dataclass(frozen=True, eq=False)
class ControlLaw:
    """One controller's sample step as a CasADi function, with its layout and settings.

    Attributes
    ----------
    name : str
        Registry name (``"nnpid-ac"``) or the class name for an unregistered instance.
    function : casadi.Function
        Inputs ``x``, ``r``, ``y``, ``p``; outputs ``x_next``, ``u``, ``diag``; all dense
        column vectors, one sample of all 4 joints.
    initial_state : numpy.ndarray
        ``x_0`` for the seed (the same initial weights as ``make_controller(name, seed)``).
    parameters : tuple of LawParameter
        The entries of ``p`` in order; ``parameter_values`` is their values.
    states : tuple of LawState
        The layout of ``x`` in order.
    diagnostics : tuple of str
        Names of the entries of ``diag`` (``"kp[1]"`` .. ``"kd[4]"``, ``"R[1]"``, ...).
    sample_period : float
        Ts (s).
    """

    name: str
    function: ca.Function
    initial_state: np.ndarray
    parameters: tuple[LawParameter, ...]
    states: tuple[LawState, ...]
    diagnostics: tuple[str, ...]
    sample_period: float

    @property
    def parameter_values(self) -> np.ndarray:
        """The values of :attr:`parameters` as the vector ``p``."""
        return np.array([p.value for p in self.parameters], dtype=float)

    def parameter_vector(self, **changes: float) -> np.ndarray:
        """``p`` with some entries changed by name (``law.parameter_vector(kappa=3.0)``).

        Raises
        ------
        ValueError
            For a name that is not a parameter (the message lists them) or a value outside
            its range.
        """
        p = self.parameter_values
        index = {q.name: i for i, q in enumerate(self.parameters)}
        for key, value in changes.items():
            if key not in index:
                raise ValueError(f"{self.name} has no parameter {key!r}; " + accepted_text(index))
            q = self.parameters[index[key]]
            if not q.accepts(value):
                raise ValueError(
                    f"{self.name}: {key} = {value!r} is outside {q.range_text()} {q.unit}"
                )
            p[index[key]] = float(value)
        return p


@dataclass(frozen=True)
class _Param:
    name: str
    value: float | np.ndarray  # scalar, or (4,) for a per-joint setting
    unit: str
    lower: float
    upper: float
    description: str
    per_joint: bool = False
    lower_open: bool = False
    upper_open: bool = False


@dataclass
class JointLawSpec:
    """What a controller contributes to its law (internal to the ``laws`` package).

    Attributes
    ----------
    name : str
        Function name (a C identifier).
    layout : list of (key, shape)
        The state dictionary's layout (from ``pack_state``).
    shared : set of str
        Keys of state entries shared by the joints (one value, e.g. ``"started"``).
    params : list of _Param
        Numeric settings.
    diagnostics : list of str
        Per-joint diagnostic names (``"kp"``, ...); the law's entries are ``"kp[1]"``, ...
    step : callable
        ``step(state, r, y, p) -> (new_state, u, diag)`` for one joint on SX: ``state`` maps
        each key to an SX scalar or a nested list (vector/matrix), ``p`` each parameter name
        to an SX scalar; ``new_state`` has the same keys and structure.
    """

    name: str
    layout: list[tuple[str, tuple[int, ...]]]
    shared: set[str]
    params: list[_Param]
    diagnostics: list[str]
    step: Callable
    cache_key: tuple = field(default=())


def _joint_shape(key: str, shape: tuple[int, ...], shared: set[str]) -> tuple[int, ...]:
    if key in shared:
        return ()
    if not shape or shape[0] != N_JOINTS:
        raise ValueError(f"state {key!r} of shape {shape} is neither shared nor per joint")
    return tuple(shape[1:])


def _nest(flat: list, shape: tuple[int, ...]):
    if not shape:
        return flat[0]
    if len(shape) == 1:
        return list(flat)
    step = int(np.prod(shape[1:]))
    return [_nest(flat[i * step : (i + 1) * step], shape[1:]) for i in range(shape[0])]


def _flatten(value) -> list:
    if isinstance(value, (list, tuple)):
        return [v for item in value for v in _flatten(item)]
    return [value]


def build_function(spec: JointLawSpec) -> ca.Function:
    """The 4-joint MX function of a per-joint spec (see the module docstring)."""
    # -- the per-joint SX function --------------------------------------------------------
    joint_shapes = [(k, _joint_shape(k, s, spec.shared)) for k, s in spec.layout]
    sizes = [int(np.prod(s)) for _, s in joint_shapes]
    xj = ca.SX.sym("x", sum(sizes))
    state, i = {}, 0
    for (key, shape), size in zip(joint_shapes, sizes, strict=True):
        state[key] = _nest([xj[i + k] for k in range(size)], shape)
        i += size
    pj = ca.SX.sym("p", len(spec.params))
    params = {q.name: pj[i] for i, q in enumerate(spec.params)}
    rj, yj = ca.SX.sym("r"), ca.SX.sym("y")
    new, u, diag = spec.step(state, rj, yj, params)
    if set(new) != set(state):
        raise RuntimeError(f"{spec.name}: the step returned keys {sorted(new)}")
    x_next = ca.vertcat(*[ca.SX(v) for key, _ in joint_shapes for v in _flatten(new[key])])
    d = ca.vertcat(*[ca.SX(diag[name]) for name in spec.diagnostics])
    joint = ca.Function(
        f"{spec.name}_joint", [xj, rj, yj, pj], [x_next, ca.SX(u), d],
        ["x", "r", "y", "p"], ["x_next", "u", "diag"], {"cse": True},
    )  # fmt: skip
    # -- the 4-joint MX wrapper (not expanded) --------------------------------------------
    offsets, off = {}, 0
    for key, shape in spec.layout:
        offsets[key] = off
        off += int(np.prod(shape))
    n_x = off
    p_index, off = [], 0
    for q in spec.params:
        p_index.append(off)
        off += N_JOINTS if q.per_joint else 1
    n_p = off
    x, r, y, p = (
        ca.MX.sym("x", n_x),
        ca.MX.sym("r", N_JOINTS),
        ca.MX.sym("y", N_JOINTS),
        ca.MX.sym("p", n_p),
    )
    outs = []
    for j in range(N_JOINTS):
        idx = []
        for (key, _), size in zip(joint_shapes, sizes, strict=True):
            base = offsets[key] if key in spec.shared else offsets[key] + j * size
            idx += range(base, base + size)
        pidx = [p_index[i] + (j if q.per_joint else 0) for i, q in enumerate(spec.params)]
        outs.append(joint(x[idx], r[j], y[j], p[pidx]))
    pieces, i = [], 0
    for (key, _), size in zip(joint_shapes, sizes, strict=True):
        if key in spec.shared:
            pieces.append(outs[0][0][i : i + size])
        else:
            pieces += [outs[j][0][i : i + size] for j in range(N_JOINTS)]
        i += size
    n_d = len(spec.diagnostics)
    diag_all = [outs[j][2][k] for k in range(n_d) for j in range(N_JOINTS)]
    return ca.Function(
        spec.name,
        [x, r, y, p],
        [ca.vertcat(*pieces), ca.vertcat(*[outs[j][1] for j in range(N_JOINTS)]),
         ca.vertcat(*diag_all) if diag_all else ca.MX(0, 1)],
        ["x", "r", "y", "p"],
        ["x_next", "u", "diag"],
    )  # fmt: skip


class LawSpecFields(Protocol):
    """What :func:`parameter_entries` and :func:`diagnostic_names` read of a law's spec: a
    :class:`JointLawSpec` or the MIMO
    :class:`~nnpid_cosim.controllers.laws.arm_base.ArmLawSpec` (which imports this module)."""

    @property
    def params(self) -> Sequence[_Param]: ...

    @property
    def diagnostics(self) -> Sequence[str]: ...


def parameter_entries(spec: LawSpecFields) -> tuple[LawParameter, ...]:
    """The :class:`LawParameter` entries of ``p`` (per-joint settings expanded, 1-based)."""
    out = []
    for q in spec.params:
        if q.per_joint:
            values = np.broadcast_to(np.asarray(q.value, dtype=float), (N_JOINTS,))
            out += [
                LawParameter(f"{q.name}[{j + 1}]", float(values[j]), q.unit, q.lower, q.upper,
                             f"{q.description} (joint {j + 1})", q.lower_open, q.upper_open)
                for j in range(N_JOINTS)
            ]  # fmt: skip
        else:
            out.append(
                LawParameter(q.name, float(q.value), q.unit, q.lower, q.upper, q.description,
                             q.lower_open, q.upper_open)
            )  # fmt: skip
    return tuple(out)


def diagnostic_names(spec: LawSpecFields) -> tuple[str, ...]:
    """``"kp[1]"`` .. ``"kp[4]"``, then the next diagnostic, ... (1-based joints)."""
    return tuple(f"{d}[{j + 1}]" for d in spec.diagnostics for j in range(N_JOINTS))
