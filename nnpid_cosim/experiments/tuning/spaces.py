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

Bounds are not final: when the best trial so far sits on a bound (in the outer
:data:`EDGE_FRACTION` of the range, in log units for a log scale) the tuner widens that
bound by :data:`WIDEN_FACTOR` (log scale) and goes on, never past the setting's hard limit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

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
]

#: Fraction of a range (log units on a log scale) at each end that counts as "on the bound".
EDGE_FRACTION: float = 0.05

#: Factor by which a log-scale bound is widened (a linear bound moves by half the range).
WIDEN_FACTOR: float = 10.0


@dataclass(frozen=True)
class Parameter:
    """One searched real setting.

    Parameters
    ----------
    name : str
        Keyword argument of the controller class.
    low, high : float
        Initial bounds (``unit``), 0 < low < high for a log scale.
    unit : str
        Unit of the setting.
    meaning : str
        One line.
    log : bool
        Sample on a log scale.
    hard_low, hard_high : float
        Limits that widening never passes (the setting's valid range).
    """

    name: str
    low: float
    high: float
    unit: str
    meaning: str
    log: bool = True
    hard_low: float = 0.0
    hard_high: float = math.inf

    def __post_init__(self) -> None:
        if not (self.hard_low <= self.low < self.high <= self.hard_high):
            raise ValueError(f"{self.name}: need hard_low <= low < high <= hard_high")
        if self.log and self.low <= 0:
            raise ValueError(f"{self.name}: a log-scale range needs low > 0, got {self.low}")


@dataclass(frozen=True)
class Choice:
    """One searched categorical setting (``choices`` are keyword values of the class)."""

    name: str
    choices: tuple[Any, ...]
    meaning: str
    unit: str = "-"


@dataclass(frozen=True)
class SearchSpace:
    """What is searched for one controller.

    Parameters
    ----------
    controller : str
        Name of the tuned controller (``pid-search`` or a learner's registry name).
    base : str
        Registry name whose class is built (``pid`` for ``pid-search``).
    parameters : tuple of Parameter or Choice
        The searched settings.
    fixed : mapping
        Settings passed unchanged to every trial.
    seeded : bool
        Whether the controller depends on the seed (random initial weights). One that does
        not is evaluated once per task when no tuning task has measurement noise (its five
        seeds would give the same run).
    """

    controller: str
    base: str
    parameters: tuple[Parameter | Choice, ...]
    fixed: Mapping[str, Any] = field(default_factory=dict)
    seeded: bool = True

    def bounds(self) -> dict[str, list[float]]:
        """The initial bounds of the real settings: ``{name: [low, high]}``."""
        return {p.name: [p.low, p.high] for p in self.parameters if isinstance(p, Parameter)}


_PROJECTION = {"kd_projection": True}
_Q = Parameter("q", 1e-9, 1e-2, "1", "random-walk variance of the weights per sample")
_VELOCITY_FILTER = Parameter("velocity_filter", 1e-4, 0.02, "s",
                             "time constant of the filtered-difference velocity")  # fmt: skip
_P0 = Parameter("p0", 1e-2, 1e2, "1", "initial weight variance P0 (S0 = sqrt(P0) I)")
_INIT_STD = Parameter("init_std", 0.1, 3.0, "1", "standard deviation of the initial weights")

#: setting -> the settings it fixes for every learner (``paper``: no projection, as in the
#: paper; ``projected``: the Kd >= 0 projection for all three)
SETTINGS: dict[str, dict[str, Any]] = {
    "paper": {"kd_projection": False},
    "projected": {"kd_projection": True},
}

#: controller -> its search space (the table of the module docstring)
SEARCH_SPACES: dict[str, SearchSpace] = {
    s.controller: s
    for s in (
        SearchSpace(
            "pid-search",
            "pid",
            (
                Parameter("kp", 2.0, 200.0, "V/rad", "proportional gain, every joint"),
                Parameter("ki", 0.1, 1000.0, "V/(rad s)", "integral gain, every joint"),
                Parameter("kd", 0.005, 2.0, "V s/rad", "derivative gain, every joint"),
            ),
            seeded=False,
        ),
        SearchSpace(
            "nnpid",
            "nnpid",
            (
                Parameter("eta_out", 1e-2, 1e3, "1", "learning rate of the output weights"),
                Parameter("eta_hidden", 1e-6, 1.0, "1", "learning rate of the hidden weights"),
                Choice("jacobian", ("fixed", "estimated"), "plant-Jacobian sign"),
            ),
            fixed=_PROJECTION,
            seeded=False,
        ),
        SearchSpace(
            "ckf-nnpid",
            "ckf-nnpid",
            (
                Parameter("kappa", 1.0, 1e3, "V/rad", "innovation gain"),
                Parameter("r", 1.0, 1e4, "V^2", "measurement-noise variance R"),
                _Q,
                _P0,
                _INIT_STD,
            ),
            fixed=_PROJECTION,
        ),
        SearchSpace(
            "nnpid-ac",
            "nnpid-ac",
            (
                Parameter("kappa", 0.5, 500.0, "V/rad", "innovation gain"),
                Parameter("horizon", 0.01, 300.0, "samples", "critic lookahead H",
                          hard_low=1e-4),
                Parameter("gamma", 0.0, 1.0, "1", "critic discount gamma", log=False,
                          hard_high=1.0),
                _Q,
                Parameter("r_min", 1e-4, 10.0, "V^2", "floor of the adaptive R"),
                Parameter("r_fading", 0.5, 0.9999, "1", "fading b of R, d_k = max(1/k, 1 - b)",
                          log=False, hard_high=0.99999),
                _P0,
                _INIT_STD,
            ),
            fixed=_PROJECTION,
        ),
        SearchSpace(
            "nnpid-ac-td",
            "nnpid-ac",
            (
                Parameter("critic_rate", 1e-3, 1.9, "1", "normalised TD(0) step alpha",
                          hard_high=1.99),
                Parameter("gamma", 0.5, 0.999, "1", "critic discount gamma", log=False,
                          hard_high=0.9999),
                _Q,
            ),
            fixed={**_PROJECTION, "critic": "td"},
        ),
        SearchSpace(
            "nnpid-ac-hdp",
            "nnpid-ac",
            (
                Parameter("critic_rate", 1e-3, 1.9, "1", "normalised HDP step alpha",
                          hard_high=1.99),
                Parameter("gamma", 0.5, 0.999, "1", "critic discount gamma", log=False,
                          hard_high=0.9999),
                Parameter("critic_control_weight", 1e-3, 1.0, "1",
                          "weight lambda of (u/u_max)^2 in the stage cost", hard_low=1e-6),
                Parameter("critic_period", 0.01, 0.02, "s", "decision period T_c", log=False,
                          hard_low=0.01, hard_high=0.02),
                _Q,
            ),
            fixed={**_PROJECTION, "critic": "hdp"},
        ),
        SearchSpace(
            "computed-torque",
            "computed-torque",
            (
                Parameter("omega_n", 2.0, 40.0, "rad/s", "natural frequency, every joint"),
                Parameter("zeta", 0.5, 2.0, "1", "damping ratio, every joint"),
                _VELOCITY_FILTER,
            ),
            seeded=False,
        ),
        SearchSpace(
            "lqr-i",
            "lqr-i",
            (
                Parameter("angle_tolerance", 1e-3, 0.5, "rad", "Bryson angle error e_max"),
                Parameter("integral_tolerance", 1e-5, 0.1, "rad s",
                          "Bryson integral error z_max"),
                _VELOCITY_FILTER,
            ),
            seeded=False,
        ),
    )
}  # fmt: skip


def setting_space(controller: str, setting: str) -> SearchSpace:
    """The search space of ``controller`` in ``setting`` (a key of :data:`SETTINGS`).

    A learner's fixed ``kd_projection`` is the setting's; a controller without a projection
    (``pid-search``) has the same space in both.
    """
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; accepted: " + ", ".join(SETTINGS))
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
            f"controller {controller!r} has no search space; accepted: " + ", ".join(SEARCH_SPACES)
        ) from None
