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
``settings.BASELINE_SETTINGS``, chosen by the rules stated there. ``nmpc`` solves QPs at
every decision; its law holds them (CasADi's ``qrqp``, generated to C with the rest), so it
runs compiled and accelerated like the others, but it has no controller FMU
(:func:`has_fmu` is False: the FMU's directional derivatives would run through the QP
solver).

Every controller's sample step is also one CasADi function (:func:`controller_law`, the
package :mod:`~nnpid_cosim.controllers.laws`), which the blocks run compiled to C by default
(``backend="casadi"``: in CasADi's virtual machine). It is the package's one implementation of
each step; the tests check it against independent numpy oracles.

The names, classes, stored settings, seed dependence, search spaces and variants are declared
once, in :mod:`~nnpid_cosim.controllers.registry`; :data:`CONTROLLERS` is its view of the
controllers. The package loads its classes on first use (reading the registry's names costs
no CasADi import).

``pid-search`` and the learning controllers use the settings stored in
:mod:`~nnpid_cosim.controllers.settings` (chosen by ``nnpid-cosim tune``, the same budget and
objective for the four, on the tuning tasks with seeds 0-4).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from .registry import controller_class, controller_names, entry, unknown_name
from .registry import make_controller as _make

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
    "has_fmu",
]

#: public name -> the submodule that defines it (imported on first use)
_LAZY = {
    "controller_law": ".laws", "law_of": ".laws", "ControlLaw": ".laws",
    "LawParameter": ".laws", "LawState": ".laws", "BACKENDS": ".base",
    "JointController": ".base", "PID": ".pid", "PAPER_GAINS": ".pid",
    "simc_pid_gains": ".pid", "PIDActor": ".actor", "GradientNNPID": ".nnpid",
    "HybridCKFNNPID": ".ckf_nnpid", "NNPIDAC": ".nnpid_ac", "PAPER_LITERAL": ".nnpid_ac",
    "ArmController": ".arm_controller", "ComputedTorque": ".computed_torque",
    "LQRI": ".lqr_i", "NMPC": ".nmpc", "BASELINE_SETTINGS": ".settings",
    "LEARNING_SETTINGS": ".settings", "PID_SEARCH_GAINS": ".settings",
    "PID_TUNED_GAINS": ".settings",
}  # fmt: skip


def __getattr__(name: str) -> Any:
    """The classes and laws (CasADi), the stored settings and the submodules on first use,
    and :data:`CONTROLLERS`."""
    value: Any
    if name == "CONTROLLERS":
        from .registry import controllers_view

        value = controllers_view()
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
    elif importlib.util.find_spec(f"{__name__}.{name}") is not None:  # a submodule
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # the same object on every access
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def _check(name: object) -> None:
    if name not in controller_names():
        raise ValueError(unknown_name(name, controller_names()))


def has_control_law(name: str) -> bool:
    """Whether the registered controller ``name`` has a CasADi step (:func:`controller_law`):
    every registered one (a class of your own may have none)."""
    from .base import JointController

    _check(name)
    cls = controller_class(name)
    return isinstance(cls, type) and issubclass(cls, JointController)


def has_fmu(name: str) -> bool:
    """Whether the registered controller ``name`` travels as a controller FMU
    (``build-fmu --controller``): a law whose class does not refuse it (``exports_fmu``;
    ``nmpc`` does)."""
    from .base import JointController

    cls = controller_class(name)
    return has_control_law(name) and issubclass(cls, JointController) and cls.exports_fmu


def controller_settings(name: str) -> dict:
    """The stored keyword arguments that :func:`make_controller` passes for ``name`` (a
    registered controller)."""
    _check(name)
    return entry(name).settings()


def make_controller(name: str, seed: int | str | None = None, *, registered: bool = True,
                    **overrides):  # fmt: skip
    """A fresh controller of the registry, or of one of its variants.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS` ("pid", "pid-tuned", "nnpid", "ckf-nnpid", "nnpid-ac",
        "nnpid-ac-stroud", "pid-search", "computed-torque", "lqr-i", "nmpc"), or a variant
        of :data:`nnpid_cosim.experiments.ablations.VARIANTS` (its controller with the
        variant's settings).
    seed : int, None or "random"
        Seed of the controller's random initial weights; None (the default) is
        :data:`nnpid_cosim.constants.DEFAULT_SEED`, ``"random"`` a drawn seed, kept as the
        controller's ``seed``.
    registered : bool
        True (the default): start from the stored settings; False: from the class
        defaults (what the tuner searches from).
    **overrides
        Keyword arguments replacing stored settings (e.g. ``ts=2e-3``, ``kd_projection=True``),
        and ``backend`` ("compiled", the default; "casadi").

    Raises
    ------
    ValueError
        For an unknown name (the message lists the accepted ones) or a retired one (the
        message names its replacement: ``nnpid-ac-stroud53`` -> ``nnpid-ac-stroud``).
    """
    return _make(name, seed, registered=registered, **overrides)
