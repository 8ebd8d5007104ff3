"""NNPID-AC: the paper's actor-critic PID-like network trained by a fifth-degree SRCKF.

One controller per joint, all four vectorised; ``docs/algorithms.md`` 4.3 step by step. Per joint
and sample k, with weights :math:`\\hat w \\in R^6`, lower square root ``S`` of their covariance,
rule points :math:`\\xi_i` and weights :math:`W_i`:

1. regressors :math:`\\rho_k = [e_k, z_k, d_k]`, :math:`e_k = r_k - y_k` (rad), with
   anti-windup (:mod:`~nnpid_cosim.controllers.regressors`);
2. plant sensitivity :math:`\\hat g_k` (rad/V, :mod:`~nnpid_cosim.controllers.sensitivity`),
   :math:`s_k = \\mathrm{sgn}\\,\\hat g_k`;
3. time update (Eqs. 10, 13): :math:`\\hat w^- = \\hat w`,
   :math:`S^- = \\mathrm{tria}([S,\\ \\sqrt q\\,I])` (``S^- = S`` for q = 0, the paper);
4. cubature points :math:`X_i = \\hat w^- + S^-\\xi_i` (the corrected Eq. 19 Jia rule, 73
   points, or Stroud 5-3, 76 points);
5. actor at every point, :math:`U_i = h(X_i; \\rho_k)` (V), :math:`\\hat u = \\sum W_i U_i`;
6. critic: one-step successor error per candidate action,
   :math:`\\hat e_i = e_k + H[(e_k - e_{k-1}) - \\hat g_k(U_i - u_{k-1})]` (rad), and the
   action-state value
   :math:`V_k = \\tfrac12 e_k^2 + \\gamma\\sum_i W_i \\tfrac12\\hat e_i^2` (rad^2);
7. signed cost replacing the innovation of Eq. 7 (V):
   :math:`\\nu_k = \\kappa\\,s_k\\sum_i W_i\\hat e_i`;
8. adaptive R (Eq. 15, floored): :math:`R_k = \\max(R_{min}, R_{k-1} + d_k(\\nu_k^2 - R_{k-1}))`
   with :math:`d_k = 1/k` (the paper) or :math:`\\max(1/k, 1 - b)` (fading, remedy 2);
9. :math:`P_{uu} = \\sum W_i (U_i - \\hat u)^2 + R_k`,
   :math:`P_{wu} = \\sum W_i (X_i - \\hat w^-)(U_i - \\hat u)`, and for signed weights the guard
   of ``docs/algorithms.md`` 2.4 (counted in :attr:`NNPIDAC.guard_events`);
10. :math:`K = P_{wu}/P_{uu}` (Eq. 8); 11. :math:`\\hat w = \\hat w^- + K\\nu_k` (Eq. 7),
    :math:`S = \\mathrm{chol}_-(S^-, K\\sqrt{P_{uu}})` (corrected Eq. 9; a failed downdate keeps
    the prior and is counted in :attr:`NNPIDAC.downdate_failures`);
12. optional projection :math:`w^1_3 \\leftarrow 0` if :math:`w^1_3 w^2_3 < 0` (effective
    :math:`K_d \\ge 0`, remedy 6);
13. :math:`u_k = h(\\hat w; \\rho_k)` with the posterior weights, saturated to +-5 V.

Options for each pitfall of ``docs/algorithms.md`` 4.5 (paper-literal value in brackets; see
:data:`PAPER_LITERAL`): ``q`` (remedy 1, [0]); ``r_fading`` and ``r_min`` (remedy 2,
[None, 0]); ``innovation`` (remedy 3, ["value"]: the nonnegative cost :math:`\\kappa V_k`);
``activation`` (remedy 4, ["logistic"]); ``p0`` and ``init`` (remedy 5, [1, "random"]);
``kd_projection`` (remedy 6, [False]); ``rule`` / ``guard_eps`` (remedy 7, ["jia5"]);
``integral`` (remedy 8, ["recurrence"]: the I pre-activation
:math:`a_{2,k} = a_{2,k-1} + w^1_2\\Delta z_k/c_I` with the memory frozen at the points);
``derivative`` / ``derivative_filter`` (remedy 9, ["error", 0]); ``sensitivity`` (remedy 10).

``critic="td"`` replaces steps 6-7 by the alternative reading of ``docs/algorithms.md`` 4.6
(:mod:`~nnpid_cosim.controllers.td_critic`): a quadratic action-state value
:math:`Q_\\theta(e, d, u)` learned by TD(0) from the stage cost, whose minimising command
:math:`u^*` gives the innovation :math:`\\nu_k = u^*_k - \\hat u` (V); the value
:math:`V_k` is then the TD target :math:`c_k + \\gamma\\sum_i W_i Q_\\theta(\\cdot, U_i)`
(normalised units: rad^2 / c_P^2).

``critic="hdp"`` is the HDP reading of ``docs/algorithms.md`` 4.8
(:mod:`~nnpid_cosim.controllers.hdp_critic`): a quadratic state value
:math:`V_\\theta(e, d)` learned by heuristic dynamic programming at decision instants every
:math:`M = \\mathrm{round}(T_c/T_s)` samples; the innovation is the minimiser of
:math:`\\tfrac12\\lambda\\bar U^2 + \\gamma V_\\theta` at the one-step successors of the cubature
points' commands minus :math:`\\hat u`, and between decision instants the filter does not step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from nnpid_cosim.errors import check_choice
from nnpid_cosim.estimation.cubature import cubature_rule
from nnpid_cosim.estimation.guard import resolve_guard_eps

from .actor import N_WEIGHTS
from .base import N_JOINTS
from .hdp_critic import (
    N_VALUE_FEATURES,
    PERIOD_RANGE,
    THETA0,
    decision_samples,
)
from .learning import FilteredLearningController
from .td_critic import N_FEATURES

if TYPE_CHECKING:  # the laws import casadi (slow): imported when a law is built
    from .laws.base import JointLawSpec

__all__ = ["NNPIDAC", "PAPER_LITERAL", "INNOVATIONS", "INTEGRALS", "CRITICS"]

#: accepted innovation modes
INNOVATIONS = ("signed", "value", "signed-sqrt")
#: accepted I-branch forms
INTEGRALS = ("state", "recurrence")
#: accepted critics: the one-step successor-error model, the TD(0)-learned quadratic
#: action-state value, or the HDP-learned quadratic state value
CRITICS = ("model", "td", "hdp")
#: the paper-literal setting (pass as ``NNPIDAC(**PAPER_LITERAL)``)
PAPER_LITERAL = {
    "rule": "jia5",
    "q": 0.0,
    "r_fading": None,
    "r_min": 0.0,
    "innovation": "value",
    "activation": "logistic",
    "p0": 1.0,
    "init": "random",
    "kd_projection": False,
    "integral": "recurrence",
    "derivative": "error",
    "derivative_filter": 0.0,
}


class NNPIDAC(FilteredLearningController):
    """The NNPID-AC controller (see the module docstring for the algorithm).

    Parameters
    ----------
    rule : {"jia5", "stroud53", "ckf3"}
        Cubature rule for the weights (n = 6). Default "jia5" (the paper's rule).
    guard_eps : float, "auto" or None
        Guard margin (``"auto"``: 0.05 for rules with negative weights, none otherwise).
    p0 : float
        Initial weight variance (dimensionless); :math:`S_0 = \\sqrt{p_0} I`.
    q : float
        Random-walk variance per sample (dimensionless); 0 = the paper.
    time_update : {"tria", "cholesky"}
        Square root of :math:`S S^T + qI` by QR of ``[S, sqrt(q) I]`` or by a Cholesky
        factorisation: the same unique factor to round-off. The law forms it by Cholesky
        either way (faster); "tria" is accepted for the files and scripts that name it.
    r0 : float
        Initial R (V^2).
    r_min : float
        Floor of R (V^2), >= 0.
    r_fading : float or None
        b of the fading weight :math:`d_k = \\max(1/k, 1 - b)`; None = the paper's 1/k.
    kappa : float
        Innovation gain (V/rad; V/rad^2 with ``innovation="value"``).
    gamma : float
        Critic discount of the successor value (dimensionless).
    horizon : float
        Critic lookahead H (samples), >= 0; H = 0 switches the critic's lookahead off (the
        innovation is then :math:`\\kappa s e`, as in CKF-NNPID).
    innovation : {"signed", "value", "signed-sqrt"}
        :math:`\\kappa s\\bar e` (default), the paper-literal cost :math:`\\kappa V_k`, or
        :math:`\\kappa\\,\\mathrm{sgn}(s\\bar e)\\sqrt{2V_k}`.
    integral : {"state", "recurrence"}
        I branch as :math:`w^1_2 z_k` or the literal recurrence.
    critic : {"model", "td", "hdp"}
        The one-step successor-error critic (default, steps 6-7), the quadratic
        action-state value learned by TD(0) (:mod:`~nnpid_cosim.controllers.td_critic`) or
        the quadratic state value learned by HDP at decision instants
        (:mod:`~nnpid_cosim.controllers.hdp_critic`). Both learned critics need
        ``gamma < 1`` and ``innovation="signed"``; ``kappa`` and ``horizon`` are unused.
    critic_rate : float
        Normalised TD(0) / HDP step :math:`\\alpha` in (0, 2) (dimensionless).
    critic_control_weight : float
        Weight :math:`\\lambda` of :math:`\\bar u^2` in the stage cost (dimensionless):
        :math:`\\ge 0` for ``critic="td"``, :math:`> 0` for ``critic="hdp"``.
    critic_warmup : float
        Samples the learned critic learns before it moves the actor, >= 0.
    critic_period : float
        Decision period :math:`T_c` of ``critic="hdp"`` (s), in [0.01, 0.02]; the critic
        and the filter act every :math:`M = \\mathrm{round}(T_c/T_s)` samples.
    **kwargs
        Actor, regressor, sensitivity, initialisation, ``kd_projection``, ``ts``, ``u_max``
        and ``seed`` options of :class:`~nnpid_cosim.controllers.learning.LearningController`.

    Attributes
    ----------
    weights, covariance, effective_gains, guard_events, downdate_failures, r_noise
        Inspectable state (see the properties).

    Notes
    -----
    The class defaults are the reading of ``docs/algorithms.md`` 4.3/4.4: Jia's rule with the
    guard, random N(0, 1) weights, p0 = 1, q = 1e-6, R0 = 1 V^2, R_min = 1e-2 V^2,
    b = 0.99, kappa = 25 V/rad, gamma = 1, H = 10 samples, bipolar activation, regressor
    scales (1 rad, 1 rad s, 5 rad/s). The registered ``nnpid-ac`` uses the set stored in
    :mod:`~nnpid_cosim.controllers.settings` (chosen on no-load, seeds 0-4);
    ``NNPIDAC(**PAPER_LITERAL)`` is the paper-literal variant.
    """

    def __init__(
        self,
        *,
        rule: str = "jia5",
        guard_eps: float | str | None = "auto",
        p0: float = 1.0,
        q: float = 1e-6,
        time_update: str = "cholesky",
        r0: float = 1.0,
        r_min: float = 1e-2,
        r_fading: float | None = 0.99,
        kappa: float = 25.0,
        gamma: float = 1.0,
        horizon: float = 10.0,
        innovation: str = "signed",
        integral: str = "state",
        critic: str = "model",
        critic_rate: float = 0.1,
        critic_control_weight: float = 0.0,
        critic_warmup: float = 100.0,
        critic_period: float = 0.01,
        **kwargs,
    ) -> None:
        check_choice("innovation", innovation, INNOVATIONS, quote=True)
        check_choice("integral", integral, INTEGRALS, quote=True)
        check_choice("critic", critic, CRITICS, quote=True)
        if critic in ("td", "hdp"):
            _check_td_settings(gamma, innovation, critic_rate, critic_control_weight,
                               critic_warmup, critic)  # fmt: skip
        if critic == "hdp":
            _check_hdp_settings(critic_control_weight, critic_period)
        if time_update not in ("tria", "cholesky"):
            raise ValueError(f"time_update must be 'tria' or 'cholesky', got {time_update!r}")
        if not p0 > 0 or not q >= 0 or not r0 > 0 or not r_min >= 0:
            raise ValueError(
                f"need p0 > 0, q >= 0, r0 > 0 V^2, r_min >= 0 V^2; got p0={p0!r}, q={q!r}, "
                f"r0={r0!r}, r_min={r_min!r}"
            )
        if r_fading is not None and not 0 < r_fading < 1:
            raise ValueError(f"r_fading must be in (0, 1) or None, got {r_fading!r}")
        if not horizon >= 0 or not gamma >= 0 or math.isinf(horizon):
            raise ValueError(
                f"need a finite horizon >= 0 samples (0: no lookahead, the critic off) and "
                f"gamma >= 0; got {horizon!r}, {gamma!r}"
            )
        self.rule = rule
        self.xi, self.rule_weights = cubature_rule(rule, N_WEIGHTS)
        self.guard_eps = resolve_guard_eps(guard_eps, self.rule_weights)
        self.p0, self.q, self.time_update = float(p0), float(q), time_update
        self.r0, self.r_min, self.r_fading = float(r0), float(r_min), r_fading
        self.kappa, self.gamma, self.horizon = float(kappa), float(gamma), float(horizon)
        self.innovation, self.integral = innovation, integral
        self.critic, self.critic_rate = critic, float(critic_rate)
        self.critic_control_weight = float(critic_control_weight)
        self.critic_warmup = float(critic_warmup)
        self.critic_period = float(critic_period)
        super().__init__(**kwargs)
        if critic == "hdp" and not decision_samples(self.critic_period, self.ts) >= 1:
            raise ValueError(
                f"critic_period={critic_period!r} s is under half the sample period ts="
                f"{self.ts!r} s: the decision period needs at least one sample"
            )

    # -- state -----------------------------------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = self._filter_initial_state(rng)
        state["R"] = np.full(N_JOINTS, self.r0)
        state["k"] = np.zeros(1)
        state["a2"] = np.zeros(N_JOINTS)
        state["value"] = np.zeros(N_JOINTS)
        state["nu"] = np.zeros(N_JOINTS)
        if self.critic == "td":
            state["theta"] = np.zeros((N_JOINTS, N_FEATURES))
            state["phi"] = np.zeros((N_JOINTS, N_FEATURES))
            state["td_error"] = np.zeros(N_JOINTS)
        elif self.critic == "hdp":
            state["theta"] = np.tile(np.asarray(THETA0, dtype=float), (N_JOINTS, 1))
            state["psi"] = np.zeros((N_JOINTS, N_VALUE_FEATURES))
            state["td_error"] = np.zeros(N_JOINTS)
        return state

    @property
    def r_noise(self) -> np.ndarray:
        """Adaptive measurement-noise variance R per joint (V^2)."""
        return self.state["R"].copy()

    # -- the law ---------------------------------------------------------------------------
    def law_spec(self) -> JointLawSpec:
        """The NNPID-AC law of this instance's settings, built by
        :func:`~nnpid_cosim.controllers.laws.learning_laws.nnpid_ac_spec`.
        It is the one sample step that the compiled block, its accelerated form and its FMU
        run."""
        from .laws.learning_laws import nnpid_ac_spec

        return nnpid_ac_spec(self)


def _check_td_settings(gamma, innovation, rate, control_weight, warmup, critic="td") -> None:
    if not gamma < 1:
        raise ValueError(f"critic={critic!r} needs a discount gamma < 1, got {gamma!r}")
    if innovation != "signed":
        raise ValueError(
            f"innovation={innovation!r} applies to critic='model'; with critic={critic!r} the "
            "innovation is the critic's minimising command minus the actor's (leave the default)"
        )
    if not 0 < rate < 2:
        raise ValueError(f"critic_rate must be in (0, 2), got {rate!r}")
    if not control_weight >= 0:
        raise ValueError(f"critic_control_weight must be >= 0, got {control_weight!r}")
    if not warmup >= 0:
        raise ValueError(f"critic_warmup must be >= 0 samples, got {warmup!r}")


def _check_hdp_settings(control_weight, period) -> None:
    if not control_weight > 0:
        raise ValueError(
            f"critic='hdp' needs a control weight critic_control_weight > 0, got {control_weight!r}"
        )
    low, high = PERIOD_RANGE
    if not low <= period <= high:
        raise ValueError(
            f"critic_period must be in [{low}, {high}] s (a decision period of 10-20 ms), "
            f"got {period!r}"
        )
