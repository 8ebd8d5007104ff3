"""The stored settings of the registered controllers (``pid-tuned``, ``pid-search``, learners).

``PID_TUNED_GAINS``
    SIMC gains (:func:`~nnpid_cosim.controllers.pid.simc_pid_gains`) for the per-joint
    linear models :math:`k/(s(\\tau s + 1))` of ``nnpid_cosim.plants.linear``
    (``joint_transfer_function(ArmParameters(), j, include_inductance=False)``, load inertia
    at the reference pose), with :math:`\\tau_c` = ``PID_TUNED_TAU_C`` and
    :math:`\\theta = T_s/2`.
``PID_SEARCH_GAINS``, ``LEARNING_SETTINGS``
    The gains of ``pid-search`` and one set of hyperparameters per learning controller
    (and per tuned ablation, ``nnpid-ac-td`` and ``nnpid-ac-hdp`` once registered),
    fixed for all joints and scenarios, read from ``nnpid_cosim/data/tuning.json``: the
    record of one run of ``nnpid-cosim tune --controller all --register`` (the same budget,
    objective, tuning tasks and seeds 0-4 for the four; :mod:`nnpid_cosim.experiments.tuning`). Do
    not
    edit it by hand: rerun the command.
``BASELINE_SETTINGS``
    The registered settings of the model-based baselines: the tuned ones of the record for
    the baselines it holds (``computed-torque`` and ``lqr-i`` are tuned with the learners'
    budget), else the rule settings ``BASELINE_RULE_SETTINGS``.
``BASELINE_RULE_SETTINGS``
    The settings of the baselines by a stated rule (no run on an evaluation seed), used
    while the record has no tuned setting for them, and always for ``nmpc``, whose weights
    are stated, not tuned: ``computed-torque`` the bandwidth rule of
    :func:`~nnpid_cosim.controllers.computed_torque.bandwidth_rule` (the largest natural
    frequency, critically damped, whose designed response to the benchmark step needs at
    most 5 V on the nominal model: 8.092 rad/s); ``lqr-i`` Bryson's rule with an angle
    error of 5 deg, the motor's no-load joint speed 316/100 rad/s and 5 deg x 0.1 s of
    integral error; ``nmpc`` the weights of :mod:`~nnpid_cosim.controllers.nmpc`. All keep
    the 5 ms velocity filter.
``TUNING_RECORD``
    Per tuned controller: the budget, the best objective value and the bounds the search
    widened, from the same file.
"""

from __future__ import annotations

import json

from nnpid_cosim.constants import TUNING_JSON

__all__ = [
    "PID_TUNED_TAU_C",
    "PID_TUNED_GAINS",
    "PID_SEARCH_GAINS",
    "LEARNING_SETTINGS",
    "TUNING_JSON",
    "TUNING_RECORD",
    "BASELINE_SETTINGS",
    "BASELINE_RULE_SETTINGS",
]

#: SIMC closed-loop time constant of ``pid-tuned`` (s)
PID_TUNED_TAU_C = 0.05

#: per-joint gains of ``pid-tuned``: Kp (V/rad), Ki (V/(rad s)), Kd (V s/rad)
PID_TUNED_GAINS = {
    "kd": (0.175018217927182, 0.1821504610022358, 0.06156937304269355, 0.025450306224652317),
    "ki": (155.11013439982926, 155.11013439982926, 155.11013439982926, 155.11013439982926),
    "kp": (32.1986739701872, 32.23398210422212, 31.63704602521449, 31.45823876373904),
}

#: settings of the baselines (keyword arguments) by the rules of the docstring
BASELINE_RULE_SETTINGS: dict[str, dict] = {
    "computed-torque": {"omega_n": 8.092, "zeta": 1.0, "velocity_filter": 5e-3},
    "lqr-i": {"angle_tolerance": 0.0872664626, "velocity_tolerance": 3.16,
              "integral_tolerance": 0.00872664626, "velocity_filter": 5e-3},
    "nmpc": {},
}  # fmt: skip

# the registered tuning record (written by ``nnpid-cosim tune --register``): TUNING_JSON,
# owned by nnpid_cosim.constants

_TUNED: dict[str, dict] = json.loads(TUNING_JSON.read_text())["controllers"]

#: registered settings of the baselines: tuned where the record has them, else the rule's
BASELINE_SETTINGS: dict[str, dict] = {
    name: dict(_TUNED[name]["settings"]) if name in _TUNED else dict(rule)
    for name, rule in BASELINE_RULE_SETTINGS.items()
}

#: gains of ``pid-search``, the same on every joint: Kp (V/rad), Ki (V/(rad s)), Kd (V s/rad)
PID_SEARCH_GAINS: dict[str, float] = {
    k: float(_TUNED["pid-search"]["settings"][k]) for k in ("kp", "ki", "kd")
}

#: hyperparameters per learning controller (keyword arguments of its class), and of the
#: learned-critic ablations ``nnpid-ac-td`` and ``nnpid-ac-hdp`` once they are registered
LEARNING_SETTINGS: dict[str, dict] = {
    name: dict(_TUNED[name]["settings"])
    for name in ("nnpid", "ckf-nnpid", "nnpid-ac", "nnpid-ac-td", "nnpid-ac-hdp")
    if name in _TUNED
}

#: per tuned controller: budget (trials), best objective value, trial, bounds widened
TUNING_RECORD: dict[str, dict] = {
    name: {
        "budget": r["budget"],
        "best_value": r["best_value"],
        "best_trial": r["best_trial"],
        "bounds_hit": [f"{h['param']} {h['side']} {h['old']:g} -> {h['new']:g}"
                       for h in r["bounds_hit"]],
    }
    for name, r in _TUNED.items()
}  # fmt: skip
