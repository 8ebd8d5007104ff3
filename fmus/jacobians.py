"""The FMUs' Jacobians from CasADi: directional derivatives and ``<ModelStructure>``.

Each FMU with a Jacobian has one CasADi function ``J(...) -> d unknowns / d knowns``
(dense, column-major in the generated C), code-generated beside the model's other
functions; the glue's ``GetDirectionalDerivative`` multiplies it by the seed. The same
function's structural sparsity gives the dependencies that ``<ModelStructure>`` declares
(:func:`dependencies`), so the declared structure and the derivatives cannot disagree.

- ``RobotArm4`` (:func:`plant_jacobians`): unknowns ``der(x)`` (12), then the outputs ``q``,
  ``qd``, ``i``; knowns the states ``x = [q, qd, i_state]`` (12), then the inputs ``u``,
  ``tau_d``. With x the full state, the rows are

  .. math:: J = \\frac{\\partial (f(x, u, \\tau_d), x)}{\\partial (x, u, \\tau_d)}

  for ``model = 1`` (full), and for ``model = 2`` (quasi-static) ``f = (f_{qs}(q, \\dot q,
  u, \\tau_d), 0)`` with ``i = i_{qs}(\\dot q, u) = (V_a - k N \\dot q)/R``.
- a controller (:func:`controller_jacobian`): ``d (u, diag) / d (r, y)`` of the sample
  evaluated from the law's current state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

__all__ = ["Jacobian", "controller_jacobian", "dependencies", "plant_jacobians"]


@dataclass(frozen=True)
class Jacobian:
    """A generated Jacobian: the function (dense ``J``) and the structure of ``J``."""

    function: ca.Function
    sparsity: ca.Sparsity


def _jacobian(name: str, outputs: ca.MX, z: ca.MX, args: list, names: list[str], call) -> Jacobian:
    """``name(*args) -> J = d outputs / d z`` dense; ``outputs`` depends on z and on the last
    of ``args`` (the parameters), ``call(args)`` is the value of z."""
    jacobian = ca.jacobian(outputs, z)
    inner = ca.Function(f"{name}_inner", [z, *args[-1:]], [ca.densify(jacobian)])
    outer = ca.Function(name, args, [inner(call(args), args[-1])], names, ["J"])
    return Jacobian(outer, jacobian.sparsity())


def plant_jacobians(model, n_joints: int) -> tuple[Jacobian, Jacobian]:
    """``arm_jacobian`` and ``arm_jacobian_quasi_static``: ``(x, u, tau_d, p) -> J``.

    Parameters
    ----------
    model : nnpid_cosim.plants.ArmModel
        The plant's CasADi model (``rhs``, ``rhs_quasi_static``, ``quasi_static_current``).
    n_joints : int
        Number of joints n (x has 3 n entries: q in rad, qd in rad/s, i_state in A).

    Returns
    -------
    tuple of Jacobian
        The full model's and the quasi-static model's, each (3 n + 3 n) x (3 n + 2 n).
    """
    n = n_joints
    z = ca.MX.sym("z", 5 * n)  # the knowns: x (3 n), u (n), tau_d (n)
    x, u, tau = z[: 3 * n], z[3 * n : 4 * n], z[4 * n :]
    p = ca.MX.sym("p", model.rhs.size1_in(3))
    full = ca.vertcat(model.rhs(x, u, tau, p), x)
    qs = ca.vertcat(
        model.rhs_quasi_static(x[: 2 * n], u, tau, p),
        ca.MX.zeros(n, 1),
        x[: 2 * n],
        model.quasi_static_current(x[n : 2 * n], u, p),
    )
    args = [ca.MX.sym("x", 3 * n), ca.MX.sym("u", n), ca.MX.sym("tau_d", n), p]
    names = ["x", "u", "tau_d", "p"]

    def call(a):
        return ca.vertcat(*a[:3])

    return (
        _jacobian("arm_jacobian", full, z, args, names, call),
        _jacobian("arm_jacobian_quasi_static", qs, z, args, names, call),
    )


def controller_jacobian(law) -> Jacobian:
    """``controller_jacobian(x, r, y, p) -> J = d (u, diag) / d (r, y)`` of a control law.

    Parameters
    ----------
    law : nnpid_cosim.controllers.ControlLaw
        The law; ``law.function(x, r, y, p) -> (x_next, u, diag)`` (r, y in rad, u in V).
    """
    f = law.function
    n_r, n_y = f.size1_in(1), f.size1_in(2)
    z = ca.MX.sym("z", n_r + n_y)
    x, p = ca.MX.sym("x", f.size1_in(0)), ca.MX.sym("p", f.size1_in(3))
    _, u, diag = f(x, z[:n_r], z[n_r:], p)
    # x is a parameter of the inner function too: pass it through
    jacobian = ca.jacobian(ca.vertcat(u, diag), z)
    inner = ca.Function("controller_jacobian_inner", [x, z, p], [ca.densify(jacobian)])
    args = [ca.MX.sym("x", f.size1_in(0)), ca.MX.sym("r", n_r), ca.MX.sym("y", n_y),
            ca.MX.sym("p", f.size1_in(3))]  # fmt: skip
    outer = ca.Function(
        "controller_jacobian", args, [inner(args[0], ca.vertcat(args[1], args[2]), args[3])],
        ["x", "r", "y", "p"], ["J"],
    )  # fmt: skip
    return Jacobian(outer, jacobian.sparsity())


def dependencies(
    jacobians: Sequence[Jacobian], unknowns: Sequence[str], knowns: Sequence[str]
) -> dict[str, list[str]]:
    """Unknown name -> the knowns it depends on (in ``knowns`` order): the union of the
    structural nonzeros of the Jacobians (rows ``unknowns``, columns ``knowns``)."""
    deps: dict[str, set[int]] = {name: set() for name in unknowns}
    for jacobian in jacobians:
        rows, cols = jacobian.sparsity.get_triplet()
        for row, col in zip(rows, cols, strict=True):
            deps[unknowns[row]].add(col)
    return {name: [knowns[c] for c in sorted(cols)] for name, cols in deps.items()}
