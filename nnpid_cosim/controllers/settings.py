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
    "kp": (32.1986739701872, 32.23398210422212, 31.63704602521449, 31.45823876373904),
    "ki": (155.11013439982926, 155.11013439982926, 155.11013439982926, 155.11013439982926),
    "kd": (0.175018217927182, 0.1821504610022358, 0.06156937304269355, 0.025450306224652317),
}

#: hyperparameters per learning controller (keyword arguments of its class)
LEARNING_SETTINGS: dict[str, dict] = {
    "nnpid": {},
    "ckf-nnpid": {},
    "nnpid-ac": {},
}

#: what the tuning script saw for the chosen settings (objective and worst final error, deg)
TUNING_RECORD: dict[str, dict] = {}
