"""The paper's controllers: PID, gradient NNPID, hybrid CKF-NNPID and NNPID-AC.

Every controller is a co-simulation block (:class:`~nnpid_cosim.controllers.base.JointController`)
with inputs ``r``, ``y`` (4 joint angles, rad) and output ``u`` (4 drive commands, V,
saturated to +-5 V), sampled at Ts = 1 ms, one independent controller per joint. The registry
maps the names used by the scenarios and the command line to configured instances:

========================  =================================================================
``pid``                   :class:`PID` with the paper's gains Kp 25, Ki 1.5, Kd -1.0
``pid-tuned``             :class:`PID` with per-joint SIMC gains (``settings.PID_TUNED_GAINS``)
``nnpid``                 :class:`GradientNNPID` (Cong & Liang sign-Jacobian gradient)
``ckf-nnpid``             :class:`HybridCKFNNPID` (third-degree CKF, innovation from e)
``nnpid-ac``              :class:`NNPIDAC`, Jia's fifth-degree rule with the guard
``nnpid-ac-stroud``       :class:`NNPIDAC` with the positive Stroud 5-3 rule (ablation)
``pid-search``            :class:`PID` with the tuner's gains (``settings.PID_SEARCH_GAINS``)
``computed-torque``       :class:`ComputedTorque`: nominal-model inverse dynamics plus PD
``lqr-i``                 :class:`LQRI`: LQR with integral action, linearised at q_ref
``nmpc``                  :class:`NMPC`: constrained nonlinear MPC (Gauss-Newton SQP, qrqp)
========================  =================================================================

The two model-based baselines are MIMO (:class:`ArmController`: one law of the whole arm's
state, the velocity from a filtered difference of ``y``); their settings are
``settings.BASELINE_SETTINGS``, chosen by the rules stated there. ``nmpc`` solves an
optimisation at every decision: it is a plain block without a CasADi step
(:func:`has_control_law` is False), so it runs in the Python master only and has no FMU.

Every controller's sample step is also one CasADi function (:func:`controller_law`, the
package :mod:`~nnpid_cosim.controllers.laws`), which the blocks run compiled to C by default;
``backend="numpy"`` selects the numpy reference (``_compute``).

``pid-search`` and the learning controllers use the settings stored in
:mod:`~nnpid_cosim.controllers.settings` (chosen by ``nnpid-cosim tune``, the same budget and
objective for the four, on the tuning tasks with seeds 0-4).
"""

from __future__ import annotations

from collections.abc import Callable

from .actor import PIDActor
from .arm_controller import ArmController
from .base import BACKENDS, JointController
from .ckf_nnpid import HybridCKFNNPID
from .computed_torque import ComputedTorque
from .laws import ControlLaw, LawParameter, LawState, controller_law, law_of
from .lqr_i import LQRI
from .nmpc import NMPC
from .nnpid import GradientNNPID
from .nnpid_ac import NNPIDAC, PAPER_LITERAL
from .pid import PAPER_GAINS, PID, simc_pid_gains
from .settings import BASELINE_SETTINGS, LEARNING_SETTINGS, PID_SEARCH_GAINS, PID_TUNED_GAINS

__all__ = [
    "CONTROLLERS",
    "make_controller",
    "controller_settings",
    "controller_law",
    "law_of",
    "ControlLaw",
    "LawParameter",
    "LawState",
    "BACKENDS",
    "JointController",
    "PID",
    "PAPER_GAINS",
    "simc_pid_gains",
    "PIDActor",
    "GradientNNPID",
    "HybridCKFNNPID",
    "NNPIDAC",
    "PAPER_LITERAL",
    "ArmController",
    "ComputedTorque",
    "LQRI",
    "NMPC",
    "has_control_law",
]

#: name -> (class, one-line description)
CONTROLLERS: dict[str, tuple[Callable[..., JointController | NMPC], str]] = {
    "pid": (PID, "discrete PID, the paper's gains (Kp 25 V/rad, Ki 1.5 V/(rad s), Kd -1 V s/rad)"),
    "pid-tuned": (PID, "discrete PID, per-joint SIMC gains on the linear joint models"),
    "nnpid": (GradientNNPID, "PID-like network, sign-Jacobian gradient learning (Cong & Liang)"),
    "ckf-nnpid": (HybridCKFNNPID, "PID-like network, third-degree CKF weight estimation"),
    "nnpid-ac": (NNPIDAC, "NNPID-AC, fifth-degree SRCKF (Jia rule, guarded) actor-critic"),
    "nnpid-ac-stroud": (NNPIDAC, "NNPID-AC with the positive Stroud 5-3 rule (ablation)"),
    "pid-search": (PID, "discrete PID, gains found by the tuner (nnpid-cosim tune)"),
    "computed-torque": (ComputedTorque, "computed torque: nominal-model inverse dynamics + PD"),
    "lqr-i": (LQRI, "LQR with integral action on the arm linearised at q_ref"),
    "nmpc": (NMPC, "constrained nonlinear MPC of the nominal arm (20 ms, 0.3 s horizon)"),
}


def has_control_law(name: str) -> bool:
    """Whether the registered controller ``name`` has a CasADi step (:func:`controller_law`):
    every one but ``nmpc``, whose command is an optimisation."""
    if name not in CONTROLLERS:
        raise ValueError(
            f"unknown controller {name!r}; accepted: " + ", ".join(repr(k) for k in CONTROLLERS)
        )
    cls = CONTROLLERS[name][0]
    return isinstance(cls, type) and issubclass(cls, JointController)


def controller_settings(name: str) -> dict:
    """The stored keyword arguments that :func:`make_controller` passes for ``name``."""
    if name not in CONTROLLERS:
        raise ValueError(
            f"unknown controller {name!r}; accepted: " + ", ".join(repr(k) for k in CONTROLLERS)
        )
    if name == "pid":
        return {}
    if name == "pid-tuned":
        return {k: tuple(v) for k, v in PID_TUNED_GAINS.items()}
    if name == "pid-search":
        return dict(PID_SEARCH_GAINS)
    if name in BASELINE_SETTINGS:
        return dict(BASELINE_SETTINGS[name])
    if name == "nnpid-ac-stroud":
        return {**LEARNING_SETTINGS["nnpid-ac"], "rule": "stroud53"}
    return dict(LEARNING_SETTINGS[name])


def make_controller(
    name: str, seed: int | str | None = None, **overrides
) -> JointController | NMPC:
    """A fresh controller of the registry.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS` ("pid", "pid-tuned", "nnpid", "ckf-nnpid", "nnpid-ac",
        "nnpid-ac-stroud", "pid-search", "computed-torque", "lqr-i", "nmpc").
    seed : int, None or "random"
        Seed of the controller's random initial weights; None (the default) is
        :data:`nnpid_cosim.constants.DEFAULT_SEED`, ``"random"`` a drawn seed, kept as the
        controller's ``seed``.
    **overrides
        Keyword arguments replacing stored settings (e.g. ``ts=2e-3``, ``kd_projection=True``),
        and ``backend`` ("compiled", the default; "casadi"; "numpy": the reference).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the accepted ones).
    """
    kwargs = controller_settings(name)
    kwargs.update(overrides)
    cls = CONTROLLERS[name][0]
    return cls(seed=seed, **kwargs)
