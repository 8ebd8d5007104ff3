"""The search space of every tuned controller, in one table with units, and the two settings.

Every setting the paper leaves open is searched (``docs/evaluation.md``, Tuning):

======================  ================  ===================  ======  ========================
controller (class)      setting           initial bounds       scale   unit / meaning
======================  ================  ===================  ======  ========================
``pid-search`` (PID)    ``kp``            [2, 200]             log     V/rad, every joint
                        ``ki``            [0.1, 1000]          log     V/(rad s), every joint
                        ``kd``            [0.005, 2]           log     V s/rad, every joint
``nnpid``               ``eta_out``       [0.01, 1000]         log     1, output-layer rate
(GradientNNPID)         ``eta_hidden``    [1e-6, 1]            log     1, hidden-layer rate
                        ``jacobian``      fixed / estimated    choice  plant-Jacobian sign
``ckf-nnpid``           ``kappa``         [1, 1000]            log     V/rad, innovation gain
(HybridCKFNNPID)        ``r``             [1, 1e4]             log     V^2, measurement variance
                        ``q``             [1e-9, 1e-2]         log     1, random-walk variance
                        ``p0``            [0.01, 100]          log     1, initial variance P0
                        ``init_std``      [0.1, 3]             log     1, initial weight scale
``nnpid-ac`` (NNPIDAC)  ``kappa``         [0.5, 500]           log     V/rad, innovation gain
                        ``horizon``       [0.01, 300]          log     samples, lookahead H
                        ``gamma``         [0, 1]               linear  1, critic discount
                        ``q``             [1e-9, 1e-2]         log     1, random-walk variance
                        ``r_min``         [1e-4, 10]           log     V^2, floor of R
                        ``r_fading``      [0.5, 0.9999]        linear  1, fading b of R
                        ``p0``            [0.01, 100]          log     1, initial variance P0
                        ``init_std``      [0.1, 3]             log     1, initial weight scale
``nnpid-ac-td``         ``critic_rate``   [1e-3, 1.9]          log     1, normalised TD(0) step
(NNPIDAC,               ``gamma``         [0.5, 0.999]         linear  1, critic discount
``critic="td"``)        ``q``             [1e-9, 1e-2]         log     1, random-walk variance
``nnpid-ac-hdp``        ``critic_rate``   [1e-3, 1.9]          log     1, normalised HDP step
(NNPIDAC,               ``gamma``         [0.5, 0.999]         linear  1, critic discount
``critic="hdp"``)       ``critic_``       [1e-3, 1]            log     1, control weight lambda
                        ``control_weight``
                        ``critic_period`` [0.01, 0.02]         linear  s, decision period T_c
                        ``q``             [1e-9, 1e-2]         log     1, random-walk variance
``computed-torque``     ``omega_n``       [2, 40]              log     rad/s, natural frequency
(ComputedTorque)        ``zeta``          [0.5, 2]             log     1, damping ratio
                        ``velocity_``     [1e-4, 0.02]         log     s, velocity filter T_f
                        ``filter``
``lqr-i`` (LQRI)        ``angle_``        [1e-3, 0.5]          log     rad, Bryson e_max
                        ``tolerance``
                        ``integral_``     [1e-5, 0.1]          log     rad s, Bryson z_max
                        ``tolerance``
                        ``velocity_``     [1e-4, 0.02]         log     s, velocity filter T_f
                        ``filter``
======================  ================  ===================  ======  ========================

The lookahead H of NNPID-AC starts at 0 in the law (``horizon=0`` switches the lookahead
off); it is searched on a log scale, which cannot hold 0 itself, from 0.01 samples with a
hard limit of 1e-4 samples for widening: at H = 0.01 the critic's part of the innovation is
about 1 % of what it is at H = 1 (it is linear in H), and the closed loop at H = 0.001 is the
H = 0 one to 0.1-0.2 %, so the lower end is the critic switched off to every practical
digit. CKF-NNPID's counterparts of NNPID-AC's filter settings are its fixed R (it has no
adaptive R, hence no floor or fading), P0 and the initial weight scale; NNPID starts from
the PID's gains (no random weights, no filter), so its counterparts are its two learning
rates and the Jacobian mode.

``nnpid-ac-td`` is the ablation of the learned critic (``docs/algorithms.md`` 4.6): NNPID-AC
with the quadratic action-state value learned by TD(0) in place of the one-step model
critic, given the same budget as the four so that its verdict is not one of tuning; its
warm-up (100 samples) and control weight (0) stay at the class defaults.
``nnpid-ac-hdp`` is the HDP reading of the critic (``docs/algorithms.md`` 4.8) with the same
budget: its control weight is searched (it must be > 0), and so is its decision period,
continuously, within its hard range of 10-20 ms (the law rounds it to whole samples, so the
objective is piecewise constant in it); its warm-up stays at 100 samples.

Two settings (:data:`SETTINGS`, :func:`setting_space`), each tuned with the same budget:
``paper``, no Kd projection for any learner (as in the paper), and ``projected``, the
effective derivative gain kept >= 0 after every weight update for all three learners
(:meth:`~nnpid_cosim.controllers.learning.LearningController._project`). :data:`SEARCH_SPACES`
holds the ``projected`` spaces. Everything else stays at the class defaults (Jia's rule
with the guard for NNPID-AC, the PID warm start for NNPID).

The spaces are declared with their controllers in :mod:`nnpid_cosim.controllers.registry`
(:data:`SEARCH_SPACES` is its view, in its ``TUNING_ORDER``); ``seeded`` is the registry's
``seed_dependent``. A setting's hard limit is the bound its control law declares
(:func:`~nnpid_cosim.controllers.registry.hard_limits`) except where the table's search
is deliberately narrower: H >= 1e-4 samples, the model critic's gamma <= 1, b <= 0.99999, the
learned critics' rate <= 1.99 and gamma <= 0.9999, the HDP control weight >= 1e-6.

Bounds are not final: when the best trial so far sits on a bound (in the outer
:data:`EDGE_FRACTION` of the range, in log units for a log scale) the tuner widens that
bound by :data:`WIDEN_FACTOR` (log scale) and goes on, never past the setting's hard limit.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from nnpid_cosim.controllers.registry import hard_limits, search_spaces_view
from nnpid_cosim.controllers.search_space import Choice, Parameter, SearchSpace
from nnpid_cosim.errors import accepted_text, check_choice

__all__ = [
    "SETTINGS",
    "setting_space",
    "EDGE_FRACTION",
    "WIDEN_FACTOR",
    "Choice",
    "Parameter",
    "SEARCH_SPACES",
    "SearchSpace",
    "get_space",
    "hard_limits",
]

#: Fraction of a range (log units on a log scale) at each end that counts as "on the bound".
EDGE_FRACTION: float = 0.05

#: Factor by which a log-scale bound is widened (a linear bound moves by half the range).
WIDEN_FACTOR: float = 10.0


#: setting -> the settings it fixes for every learner (``paper``: no projection, as in the
#: paper; ``projected``: the Kd >= 0 projection for all three)
SETTINGS: dict[str, dict[str, Any]] = {
    "paper": {"kd_projection": False},
    "projected": {"kd_projection": True},
}

#: controller -> its search space (the table of the module docstring): the registry's view
SEARCH_SPACES: dict[str, SearchSpace] = search_spaces_view()


def setting_space(controller: str, setting: str) -> SearchSpace:
    """The search space of ``controller`` in ``setting`` (a key of :data:`SETTINGS`).

    A learner's fixed ``kd_projection`` is the setting's; a controller without a projection
    (``pid-search``) has the same space in both.
    """
    check_choice("setting", setting, SETTINGS)
    space = get_space(controller)
    if "kd_projection" not in space.fixed:
        return space
    return replace(space, fixed={**space.fixed, **SETTINGS[setting]})


def get_space(controller: str) -> SearchSpace:
    """The search space of ``controller``; a ``ValueError`` lists the tunable names."""
    try:
        return SEARCH_SPACES[controller]
    except (KeyError, TypeError):
        raise ValueError(
            f"controller {controller!r} has no search space; " + accepted_text(SEARCH_SPACES)
        ) from None
