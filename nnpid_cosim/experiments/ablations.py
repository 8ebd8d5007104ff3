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

The variants are declared with their controllers in :mod:`nnpid_cosim.controllers.registry`;
:data:`VARIANTS` is its view (the same order). The positive Stroud 5-3 rule is the registered
controller ``nnpid-ac-stroud`` (a row of every table); the variant ``nnpid-ac-stroud53``,
the same configuration under a second name, was retired: looking it up raises a ``KeyError``
naming ``nnpid-ac-stroud``.
"""

from __future__ import annotations

from nnpid_cosim.controllers.registry import RETIRED, Variant, unknown_name, variants_view

__all__ = [
    "Variant",
    "VARIANTS",
    "CLAIM_VARIANTS",
    "ABLATION_VARIANTS",
    "ABLATION_SCENARIOS",
    "CLAIM_SCENARIOS",
    "WARM_START_VARIANTS",
]


class _Variants(dict):
    """``name -> Variant``; a retired name's ``KeyError`` names its replacement."""

    def __missing__(self, name: str) -> Variant:
        if name in RETIRED:
            raise KeyError(unknown_name(name, tuple(self), "variant"))
        raise KeyError(name)


#: every variant, by name (the registry's view)
VARIANTS: dict[str, Variant] = _Variants(variants_view())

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
