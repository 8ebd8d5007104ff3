"""HybridCKFNNPID: the PID-like network with third-degree CKF weight estimation.

The hybrid CKF-NNPID of Sento & Kitjaidure (2017), reference [19] of the paper, in the
concrete reading of ``docs/algorithms.md`` 4.2 (its text was not available; the NNPID-AC paper
says it "uses the prediction algorithm of the next updated weights according to only the
error of the system" and starts from random weights). Per joint and sample k:

1. regressors :math:`\\rho_k = [e_k, z_k, d_k]` and the plant-sensitivity sign
   :math:`s_k` (:mod:`~nnpid_cosim.controllers.sensitivity`);
2. time update ("gradient fusion"): :math:`\\hat w^- = \\hat w + \\Delta w_{BP}` with
   :math:`\\Delta w_{BP} = \\eta_{BP}\\,s_k\\,e_k\\,\\widehat{\\partial u/\\partial w}`, the
   statistical-linearisation gradient :math:`P^{-1}P_{wu}` of the previous step (default
   :math:`\\eta_{BP} = 0`), and :math:`P^- = P + qI` (square root by QR or Cholesky);
3. CKF-3 points :math:`X_i = \\hat w^- + S^-\\xi_i` (2n = 12), :math:`U_i = h(X_i; \\rho_k)` (V),
   :math:`P_{uu} = \\sum W(U_i - \\hat u)^2 + R` with a fixed ``R`` (V^2), :math:`P_{wu}`;
4. innovation from the error alone, :math:`\\nu_k = \\kappa\\,s_k\\,e_k` (V);
5. :math:`K = P_{wu}/P_{uu}`, :math:`\\hat w = \\hat w^- + K\\nu_k`,
   :math:`S = \\mathrm{chol}_-(S^-, K\\sqrt{P_{uu}})`;
6. "inner loop": steps 3-5 repeated ``inner_iterations`` = M times at the updated mean with
   :math:`\\nu_k/M` (M = 1 by default);
7. optional projection to an effective Kd >= 0 (``kd_projection``);
8. :math:`u_k = h(\\hat w; \\rho_k)`, saturated to +-5 V.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nnpid_cosim.estimation.cubature import cubature_rule
from nnpid_cosim.estimation.guard import resolve_guard_eps

from .actor import N_WEIGHTS
from .base import N_JOINTS
from .learning import FilteredLearningController

if TYPE_CHECKING:  # the laws import casadi (slow): imported when a law is built
    from .laws.base import JointLawSpec

__all__ = ["HybridCKFNNPID"]


class HybridCKFNNPID(FilteredLearningController):
    """Hybrid CKF-NNPID (see the module docstring).

    Parameters
    ----------
    rule : {"ckf3", "jia5", "stroud53"}
        Cubature rule; default the third-degree "ckf3" of [19].
    guard_eps : float, "auto" or None
        Guard margin for rules with negative weights.
    p0 : float
        Initial weight variance (dimensionless).
    q : float
        Random-walk variance per sample (dimensionless), >= 0.
    time_update : {"tria", "cholesky"}
        How the square root of :math:`S S^T + qI` is formed (as for
        :class:`~nnpid_cosim.controllers.nnpid_ac.NNPIDAC`: the law uses Cholesky).
    r : float
        Fixed measurement-noise variance R (V^2), > 0.
    kappa : float
        Innovation gain (V/rad).
    inner_iterations : int
        M >= 1 (the "inner loop").
    eta_bp : float
        Gradient-fusion step (dimensionless per rad), >= 0; 0 disables it.
    **kwargs
        Options of :class:`~nnpid_cosim.controllers.learning.LearningController`
        (default ``init="random"``, ``activation="bipolar"``).

    Attributes
    ----------
    weights, covariance, effective_gains, guard_events, downdate_failures
        Inspectable state.
    """

    def __init__(
        self,
        *,
        rule: str = "ckf3",
        guard_eps: float | str | None = "auto",
        p0: float = 1.0,
        q: float = 1e-6,
        time_update: str = "cholesky",
        r: float = 1.0,
        kappa: float = 25.0,
        inner_iterations: int = 1,
        eta_bp: float = 0.0,
        **kwargs,
    ) -> None:
        if time_update not in ("tria", "cholesky"):
            raise ValueError(f"time_update must be 'tria' or 'cholesky', got {time_update!r}")
        if not p0 > 0 or not q >= 0 or not r > 0 or not eta_bp >= 0:
            raise ValueError(
                f"need p0 > 0, q >= 0, r > 0 V^2, eta_bp >= 0; got {p0!r}, {q!r}, {r!r}, {eta_bp!r}"
            )
        if isinstance(inner_iterations, bool) or not isinstance(inner_iterations, int):
            raise ValueError(f"inner_iterations must be an int >= 1, got {inner_iterations!r}")
        if inner_iterations < 1:
            raise ValueError(f"inner_iterations must be >= 1, got {inner_iterations!r}")
        self.rule = rule
        self.xi, self.rule_weights = cubature_rule(rule, N_WEIGHTS)
        self.guard_eps = resolve_guard_eps(guard_eps, self.rule_weights)
        self.p0, self.q, self.time_update = float(p0), float(q), time_update
        self.r, self.kappa = float(r), float(kappa)
        self.inner_iterations, self.eta_bp = inner_iterations, float(eta_bp)
        super().__init__(**kwargs)

    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = self._filter_initial_state(rng)
        state["slg"] = np.zeros((N_JOINTS, N_WEIGHTS))
        return state

    def law_spec(self) -> JointLawSpec:
        """The CKF-NNPID law of this instance's settings, built by
        :func:`~nnpid_cosim.controllers.laws.learning_laws.ckf_nnpid_spec`.
        It is the one sample step that the compiled block, its accelerated form and its FMU
        run."""
        from .laws.learning_laws import ckf_nnpid_spec

        return ckf_nnpid_spec(self)
