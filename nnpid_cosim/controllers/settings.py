"""The stored settings of the registered controllers (``pid-tuned`` and the learners).

Written by ``scripts/tune_learning_controllers.py``; do not edit by hand -- rerun the script.

``PID_TUNED_GAINS``
    SIMC gains (:func:`~nnpid_cosim.controllers.pid.simc_pid_gains`) for the per-joint
    linear models :math:`k/(s(\\tau s + 1))` of ``nnpid_cosim.plants.linear``
    (``joint_transfer_function(ArmParameters(), j, include_inductance=False)``, load inertia
    at the reference pose), with :math:`\\tau_c` = ``PID_TUNED_TAU_C`` and
    :math:`\\theta = T_s/2`.
``LEARNING_SETTINGS``
    One set of hyperparameters per learning controller, fixed for all joints and scenarios,
    chosen on the ``no-load`` benchmark with seeds 0-4 only (see the script's docstring for
    the grid and the objective).
"""

from __future__ import annotations

__all__ = ["PID_TUNED_TAU_C", "PID_TUNED_GAINS", "LEARNING_SETTINGS", "TUNING_RECORD"]

#: SIMC closed-loop time constant of ``pid-tuned`` (s)
PID_TUNED_TAU_C = 0.05

#: per-joint gains of ``pid-tuned``: Kp (V/rad), Ki (V/(rad s)), Kd (V s/rad)
PID_TUNED_GAINS = {
    "kd": (0.175018217927182, 0.1821504610022358, 0.06156937304269355, 0.025450306224652317),
    "ki": (155.11013439982926, 155.11013439982926, 155.11013439982926, 155.11013439982926),
    "kp": (32.1986739701872, 32.23398210422212, 31.63704602521449, 31.45823876373904),
}

#: hyperparameters per learning controller (keyword arguments of its class)
LEARNING_SETTINGS: dict[str, dict] = {
    "ckf-nnpid": {"kappa": 100.0, "kd_projection": True, "q": 1e-06, "r": 100.0},
    "nnpid": {"eta_hidden": 0.0, "eta_out": 10.0, "jacobian": "fixed"},
    "nnpid-ac": {"horizon": 10.0, "kappa": 5.0, "kd_projection": True, "q": 0.0001},
}

#: what the tuning script saw for the chosen settings (no-load, seeds 0-4)
TUNING_RECORD: dict[str, dict] = {
    "ckf-nnpid": {
        "max_total_iae_deg_s": 30.227,
        "score": 31.8793,
        "worst_chatter_V": 0.0,
        "worst_final_error_deg": 0.1374,
    },
    "nnpid": {
        "max_total_iae_deg_s": 31.0815,
        "score": 32.6615,
        "worst_chatter_V": 0.0001,
        "worst_final_error_deg": 0.0699,
    },
    "nnpid-ac": {
        "max_total_iae_deg_s": 31.5422,
        "score": 31.6983,
        "worst_chatter_V": 0.0,
        "worst_final_error_deg": 0.0289,
    },
    "nnpid-ac-stroud": {
        "max_total_iae_deg_s": 31.3933,
        "score": 31.8874,
        "worst_chatter_V": 0.0,
        "worst_final_error_deg": 0.0325,
    },
}
