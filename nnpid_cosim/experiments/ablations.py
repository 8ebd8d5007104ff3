"""The registered variants of NNPID-AC that ``reproduce`` runs beside the controllers.

Each variant is a registered controller (``nnpid-ac`` unless said) with some settings
replaced (the keyword arguments of its class); everything else, including the seeds, is the
same, so a variant is compared with ``nnpid-ac`` paired by seed.

==========================  ==============================================================
variant                     what changes
==========================  ==============================================================
``nnpid-ac-ckf3``           the third-degree spherical-radial rule (2n points) instead of
                            Jia's fifth-degree rule: the claim that the fifth-degree rule is
                            more accurate (run by every ``reproduce``)
``nnpid-ac-stroud53``       the positive Stroud 5-3 fifth-degree rule
``nnpid-ac-h1``             critic lookahead H = 1 exactly (the registered H is the tuner's)
``nnpid-ac-h10``            critic lookahead H = 10 (the class default)
``nnpid-ac-no-projection``  without the projection to an effective Kd >= 0
``nnpid-ac-paper-literal``  the paper read literally (``PAPER_LITERAL`` of the controllers)
``nnpid-ac-td``             a critic that learns: a quadratic action-state value in (e, d, u)
                            updated by TD(0) instead of the one-step model critic (the
                            alternative reading of ``docs/algorithms.md`` 4.6, after the
                            paper's references 22-24), with the settings that
                            ``nnpid-cosim tune --controller nnpid-ac-td`` registered (the
                            same budget, objective and seeds as ``nnpid-ac``)
``nnpid-ac-hdp``            the HDP reading of the critic (``docs/algorithms.md`` 4.8): a
                            quadratic state value V(e, d) learned by heuristic dynamic
                            programming at decision instants every 10-20 ms, the actor
                            pulled to the command minimising the control cost plus the
                            discounted value at the one-step successors of the cubature
                            points; the settings ``nnpid-cosim tune --controller
                            nnpid-ac-hdp`` registered, else ``HDP_DEFAULTS`` of
                            :mod:`~nnpid_cosim.controllers.hdp_critic`
``nnpid-ac-pid-init``       warm-started: the weights start at the paper's PID gains
                            (``init="pid"``) instead of random ones
``ckf-nnpid-pid-init``      Hybrid CKF-NNPID warm-started the same way: with NNPID (which
                            starts from the PID already) the three learning rules then start
                            from equal knowledge (:data:`WARM_START_VARIANTS`)
==========================  ==============================================================

:data:`CLAIM_VARIANTS` (``nnpid-ac-ckf3``, ``nnpid-ac-hdp`` and the two warm-started
learners) run with every ``reproduce``, on :data:`CLAIM_SCENARIOS`; :data:`ABLATION_VARIANTS` with
``reproduce --ablations``, on :data:`ABLATION_SCENARIOS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "Variant",
    "VARIANTS",
    "CLAIM_VARIANTS",
    "ABLATION_VARIANTS",
    "ABLATION_SCENARIOS",
    "CLAIM_SCENARIOS",
    "WARM_START_VARIANTS",
]


@dataclass(frozen=True)
class Variant:
    """A registered controller with some settings replaced.

    Attributes
    ----------
    name : str
        The variant's name (the ``controller`` column of ``ablations/metrics.csv``).
    controller : str
        The registered controller it changes.
    options : dict
        The replaced settings (keyword arguments of the controller's class).
    description : str
        What it changes and why it is run.
    """

    name: str
    controller: str
    options: dict[str, Any] = field(default_factory=dict)
    description: str = ""


def _paper_literal() -> dict[str, Any]:
    from nnpid_cosim.controllers import PAPER_LITERAL

    return dict(PAPER_LITERAL)


def _learned_critic() -> dict[str, Any]:
    """The registered settings of the TD(0) critic (they replace all the critic's settings of
    ``nnpid-ac``; ``kappa`` and ``horizon`` are unused with ``critic="td"``)."""
    from nnpid_cosim.controllers.settings import LEARNING_SETTINGS

    return dict(LEARNING_SETTINGS["nnpid-ac-td"])


def _hdp_critic() -> dict[str, Any]:
    """The registered settings of the HDP critic, or its stated defaults until a tuning run
    registers them (``kappa`` and ``horizon`` are unused with ``critic="hdp"``)."""
    from nnpid_cosim.controllers.hdp_critic import HDP_DEFAULTS
    from nnpid_cosim.controllers.settings import LEARNING_SETTINGS

    return dict(LEARNING_SETTINGS.get("nnpid-ac-hdp", HDP_DEFAULTS))


#: every variant, by name
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("nnpid-ac-ckf3", "nnpid-ac", {"rule": "ckf3"},
                "third-degree spherical-radial rule instead of Jia's fifth-degree rule"),
        Variant("nnpid-ac-stroud53", "nnpid-ac", {"rule": "stroud53"},
                "positive Stroud 5-3 fifth-degree rule instead of Jia's"),
        Variant("nnpid-ac-h1", "nnpid-ac", {"horizon": 1.0},
                "critic lookahead H = 1 (one step) instead of the registered H"),
        Variant("nnpid-ac-h10", "nnpid-ac", {"horizon": 10.0},
                "critic lookahead H = 10 (the class default) instead of the registered H"),
        Variant("nnpid-ac-no-projection", "nnpid-ac", {"kd_projection": False},
                "without the projection to an effective Kd >= 0"),
        Variant("nnpid-ac-paper-literal", "nnpid-ac", _paper_literal(),
                "the paper read literally: no process noise, no R floor or fading, value "
                "innovation, logistic hidden layer, random weights, no Kd projection"),
        Variant("nnpid-ac-td", "nnpid-ac", _learned_critic(),
                "a learned critic: a quadratic action-state value in (e, d, u) updated by "
                "TD(0), whose minimising command the actor is pulled to (tuned, same budget)"),
        Variant("nnpid-ac-hdp", "nnpid-ac", _hdp_critic(),
                "the HDP reading: a quadratic state value V(e, d) learned at 10-20 ms decision "
                "instants, the actor pulled to the minimiser of the control cost plus the "
                "discounted value at the points' one-step successors (tuned, same budget)"),
        Variant("nnpid-ac-pid-init", "nnpid-ac", {"init": "pid"},
                "warm-started at the paper's PID gains (init='pid') instead of random weights"),
        Variant("ckf-nnpid-pid-init", "ckf-nnpid", {"init": "pid"},
                "Hybrid CKF-NNPID warm-started at the paper's PID gains (init='pid')"),
    )
}  # fmt: skip

#: the warm-started learners, compared with each other and with NNPID (the PID start too)
WARM_START_VARIANTS: tuple[str, ...] = ("nnpid-ac-pid-init", "ckf-nnpid-pid-init")

#: variants every ``reproduce`` runs: the rule claim needs the third-degree rule; the HDP
#: critic is the closest reading of the paper's critic that learns, and the warm-started
#: learners start from equal knowledge, both asked of the question the evaluation decides
CLAIM_VARIANTS: tuple[str, ...] = ("nnpid-ac-ckf3", "nnpid-ac-hdp", *WARM_START_VARIANTS)

#: variants ``reproduce --ablations`` adds
ABLATION_VARIANTS: tuple[str, ...] = tuple(VARIANTS)

#: scenarios of the claim variants (those of the paper's Table 1 and its no-load claim)
CLAIM_SCENARIOS: tuple[str, ...] = ("no-load", "max-load")

#: scenarios of the ablations
ABLATION_SCENARIOS: tuple[str, ...] = ("no-load", "max-load", "small-step", "sine-tracking")
