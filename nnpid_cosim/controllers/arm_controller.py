"""The MIMO controller base: a controller whose law needs the whole arm's state at once.

:class:`ArmController` keeps the block, stepper and iosys plumbing of
:class:`~nnpid_cosim.controllers.base.JointController` (ports ``r``, ``y``: 4 joint angles,
rad; ``u``: 4 drive commands, V; ``sample_period = Ts``; the packed state; the compiled
runner), which is written for 4-vectors, but its law is one CasADi function of all four
joints (:class:`~nnpid_cosim.controllers.laws.arm_base.ArmLawSpec`) instead of four joint
copies. That law is the only statement of the step (one source of truth), run in CasADi's
virtual machine with ``backend="casadi"`` and as generated C with ``"compiled"`` (the
default).

The state of every subclass starts with the velocity estimator's memories (``y_prev`` rad,
``qd_est`` rad/s, ``started``), see
:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`. The initial state does not
depend on the seed: these controllers are deterministic, and the seed is accepted only for a
uniform interface.
"""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS, JointController

__all__ = ["ArmController", "DEFAULT_VELOCITY_FILTER"]

#: time constant of the filtered-difference velocity estimate (s)
DEFAULT_VELOCITY_FILTER = 5e-3


class ArmController(JointController):
    """Base class of the MIMO baselines (see the module docstring).

    Parameters
    ----------
    ts : float
        Control period (s). Default 1e-3.
    u_max : float
        Command saturation (V). Default 5.
    velocity_filter : float
        Time constant T_f (s) of the filtered-difference velocity estimate, >= 0. Default
        5e-3.
    seed : int or None
        Unused (deterministic); accepted for a uniform interface.
    backend : {"compiled", "casadi"}
        Who evaluates the CasADi law (see the module docstring).

    Notes
    -----
    Subclasses set their settings before calling ``super().__init__`` and implement
    ``_extra_state() -> dict`` (their own state entries, 4-vectors of zeros) and
    ``law_spec() -> ArmLawSpec``.
    """

    def __init__(
        self,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        velocity_filter: float = DEFAULT_VELOCITY_FILTER,
        seed: int | None = None,
        backend: str = "compiled",
    ) -> None:
        if not np.isfinite(velocity_filter) or velocity_filter < 0:
            raise ValueError(
                f"velocity_filter must be a time constant >= 0 s, got {velocity_filter!r}"
            )
        self.velocity_filter = float(velocity_filter)
        super().__init__(ts=ts, u_max=u_max, seed=seed, backend=backend)

    # -- to be provided by subclasses ------------------------------------------------------
    def _extra_state(self) -> dict[str, np.ndarray]:
        return {}

    # -- the JointController hooks ---------------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = {
            "y_prev": np.zeros(N_JOINTS),
            "qd_est": np.zeros(N_JOINTS),
            "started": np.zeros(1),
        }
        state.update(self._extra_state())
        return state
