"""The one registry: every registered controller and variant, declared once.

Each :class:`Registered` entry states, for one name: the class (by import path, loaded on
first use, so that reading the registry costs no CasADi import), a one-line description,
where its stored settings come from, whether a run depends on its seed
(``seed_dependent``: random initial weights), its tuner's search space if it is tuned, and,
for a variant, the controller it changes and the settings it replaces. The readers' tables
are views of :data:`REGISTRY`, in its order:

* :data:`nnpid_cosim.controllers.CONTROLLERS` -- the controllers (``name -> (class,
  description)``);
* :data:`nnpid_cosim.experiments.ablations.VARIANTS` -- the variants;
* :data:`nnpid_cosim.experiments.tuning.spaces.SEARCH_SPACES` -- the search spaces, in
  :data:`TUNING_ORDER`.

There is one constructor, :func:`make_controller` (a controller or a variant by name, with
its stored settings, or from the class defaults for the tuner).

A retired name (:data:`RETIRED`) is refused with a message naming its replacement:
``nnpid-ac-stroud53`` was a variant identical to the registered controller
``nnpid-ac-stroud`` (NNPID-AC with the positive Stroud 5-3 rule).
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from nnpid_cosim.errors import choice_message

from .search_space import Choice, Parameter, SearchSpace

__all__ = [
    "Registered",
    "Variant",
    "REGISTRY",
    "RETIRED",
    "TUNING_ORDER",
    "entry",
    "controller_names",
    "variant_names",
    "controller_class",
    "stored_settings",
    "make_controller",
    "controllers_view",
    "variants_view",
    "search_spaces_view",
    "law_bounds",
    "setting_units",
    "hard_limits",
    "unknown_name",
]

INF = math.inf


@dataclass(frozen=True)
class Variant:
    """A registered controller with some settings replaced (a view of a variant entry).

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


@dataclass(frozen=True)
class Registered:
    """One registered name: a controller, or a variant of one.

    Attributes
    ----------
    name : str
        The registry name.
    description : str
        One line.
    seed_dependent : bool
        Whether its initial state (so a run without measurement noise) depends on the seed.
    cls : str
        ``"module:Class"`` of a controller (empty for a variant: the class of ``of``).
    settings : callable
        ``() -> dict``: a controller's stored settings (keyword arguments of its class).
    of : str
        For a variant, the controller it changes (empty for a controller).
    options : callable
        For a variant, ``() -> dict``: the settings it replaces.
    search : tuple of Parameter or Choice
        The tuner's searched settings (empty: not tuned).
    search_fixed : mapping
        Settings every trial passes (the tuner builds from the class defaults).
    search_base : str
        The name whose class the tuner builds (default: ``of``, else the name).
    """

    name: str
    description: str
    seed_dependent: bool
    cls: str = ""
    settings: Callable[[], dict] = dict
    of: str = ""
    options: Callable[[], dict] = dict
    search: tuple[Parameter | Choice, ...] = ()
    search_fixed: Mapping[str, Any] = field(default_factory=dict)
    search_base: str = ""

    @property
    def is_variant(self) -> bool:
        """Whether the entry is a variant of another controller."""
        return bool(self.of)

    def search_space(self) -> SearchSpace | None:
        """The tuner's :class:`SearchSpace` (None when the entry is not tuned)."""
        if not self.search:
            return None
        base = self.search_base or self.of or self.name
        return SearchSpace(self.name, base, self.search, dict(self.search_fixed),
                           seeded=self.seed_dependent)  # fmt: skip


# -- the stored settings -----------------------------------------------------------------------
def _pid_tuned() -> dict:
    from .settings import PID_TUNED_GAINS

    return {k: tuple(v) for k, v in PID_TUNED_GAINS.items()}


def _pid_search() -> dict:
    from .settings import PID_SEARCH_GAINS

    return dict(PID_SEARCH_GAINS)


def _learned(name: str) -> Callable[[], dict]:
    def stored() -> dict:
        from .settings import LEARNING_SETTINGS

        return dict(LEARNING_SETTINGS[name])

    return stored


def _baseline(name: str) -> Callable[[], dict]:
    def stored() -> dict:
        from .settings import BASELINE_SETTINGS

        return dict(BASELINE_SETTINGS[name])

    return stored


def _stroud() -> dict:
    return {**_learned("nnpid-ac")(), "rule": "stroud53"}


def _paper_literal() -> dict:
    from .nnpid_ac import PAPER_LITERAL

    return dict(PAPER_LITERAL)


def _td_critic() -> dict:
    """The registered settings of the TD(0) critic (they replace all the critic's settings of
    ``nnpid-ac``; ``kappa`` and ``horizon`` are unused with ``critic="td"``)."""
    return _learned("nnpid-ac-td")()


def _hdp_critic() -> dict:
    """The registered settings of the HDP critic, or its stated defaults until a tuning run
    registers them (``kappa`` and ``horizon`` are unused with ``critic="hdp"``)."""
    from .hdp_critic import HDP_DEFAULTS
    from .settings import LEARNING_SETTINGS

    return dict(LEARNING_SETTINGS.get("nnpid-ac-hdp", HDP_DEFAULTS))


def _fixed(options: dict) -> Callable[[], dict]:
    return lambda: dict(options)


# -- the search spaces' shared settings ----------------------------------------------------
_PROJECTION = {"kd_projection": True}
_Q = Parameter("q", 1e-9, 1e-2, "1", "random-walk variance of the weights per sample")
_VELOCITY_FILTER = Parameter("velocity_filter", 1e-4, 0.02, "s",
                             "time constant of the filtered-difference velocity")  # fmt: skip
_P0 = Parameter("p0", 1e-2, 1e2, "1", "initial weight variance P0 (S0 = sqrt(P0) I)")
_INIT_STD = Parameter("init_std", 0.1, 3.0, "1", "standard deviation of the initial weights")
_PID_GAINS = (
    Parameter("kp", 2.0, 200.0, "V/rad", "proportional gain, every joint"),
    Parameter("ki", 0.1, 1000.0, "V/(rad s)", "integral gain, every joint"),
    Parameter("kd", 0.005, 2.0, "V s/rad", "derivative gain, every joint"),
)
_NNPID_AC = (
    Parameter("kappa", 0.5, 500.0, "V/rad", "innovation gain"),
    Parameter("horizon", 0.01, 300.0, "samples", "critic lookahead H", hard_low=1e-4),
    Parameter("gamma", 0.0, 1.0, "1", "critic discount gamma", log=False, hard_high=1.0),
    _Q,
    Parameter("r_min", 1e-4, 10.0, "V^2", "floor of the adaptive R"),
    Parameter("r_fading", 0.5, 0.9999, "1", "fading b of R, d_k = max(1/k, 1 - b)",
              log=False, hard_high=0.99999),
    _P0,
    _INIT_STD,
)  # fmt: skip
_TD = (
    Parameter("critic_rate", 1e-3, 1.9, "1", "normalised TD(0) step alpha", hard_high=1.99),
    Parameter("gamma", 0.5, 0.999, "1", "critic discount gamma", log=False, hard_high=0.9999),
    _Q,
)
_HDP = (
    Parameter("critic_rate", 1e-3, 1.9, "1", "normalised HDP step alpha", hard_high=1.99),
    Parameter("gamma", 0.5, 0.999, "1", "critic discount gamma", log=False, hard_high=0.9999),
    Parameter("critic_control_weight", 1e-3, 1.0, "1",
              "weight lambda of (u/u_max)^2 in the stage cost", hard_low=1e-6),
    Parameter("critic_period", 0.01, 0.02, "s", "decision period T_c", log=False),
    _Q,
)  # fmt: skip

_NNPIDAC = "nnpid_cosim.controllers.nnpid_ac:NNPIDAC"
_PID = "nnpid_cosim.controllers.pid:PID"

#: every registered name, in the order of the tables (controllers and variants interleaved;
#: each view keeps this order)
REGISTRY: tuple[Registered, ...] = (
    Registered("pid", "discrete PID, the paper's gains (Kp 25 V/rad, Ki 1.5 V/(rad s), "
               "Kd -1 V s/rad)", False, _PID),
    Registered("pid-tuned", "discrete PID, per-joint SIMC gains on the linear joint models",
               False, _PID, _pid_tuned),
    Registered("nnpid", "PID-like network, sign-Jacobian gradient learning (Cong & Liang)",
               False, "nnpid_cosim.controllers.nnpid:GradientNNPID", _learned("nnpid"),
               search=(Parameter("eta_out", 1e-2, 1e3, "1", "learning rate of the output "
                                 "weights"),
                       Parameter("eta_hidden", 1e-6, 1.0, "1", "learning rate of the hidden "
                                 "weights"),
                       Choice("jacobian", ("fixed", "estimated"), "plant-Jacobian sign")),
               search_fixed=_PROJECTION),
    Registered("ckf-nnpid", "PID-like network, third-degree CKF weight estimation", True,
               "nnpid_cosim.controllers.ckf_nnpid:HybridCKFNNPID", _learned("ckf-nnpid"),
               search=(Parameter("kappa", 1.0, 1e3, "V/rad", "innovation gain"),
                       Parameter("r", 1.0, 1e4, "V^2", "measurement-noise variance R"),
                       _Q, _P0, _INIT_STD),
               search_fixed=_PROJECTION),
    Registered("nnpid-ac", "NNPID-AC, fifth-degree SRCKF (Jia rule, guarded) actor-critic",
               True, _NNPIDAC, _learned("nnpid-ac"), search=_NNPID_AC,
               search_fixed=_PROJECTION),
    Registered("nnpid-ac-ckf3", "third-degree spherical-radial rule instead of Jia's "
               "fifth-degree rule", True, of="nnpid-ac", options=_fixed({"rule": "ckf3"})),
    Registered("nnpid-ac-h1", "critic lookahead H = 1 (one step) instead of the registered H",
               True, of="nnpid-ac", options=_fixed({"horizon": 1.0})),
    Registered("nnpid-ac-h10", "critic lookahead H = 10 (the class default) instead of the "
               "registered H", True, of="nnpid-ac", options=_fixed({"horizon": 10.0})),
    Registered("nnpid-ac-no-projection", "without the projection to an effective Kd >= 0",
               True, of="nnpid-ac", options=_fixed({"kd_projection": False})),
    Registered("nnpid-ac-paper-literal", "the paper read literally: no process noise, no R "
               "floor or fading, value innovation, logistic hidden layer, random weights, no "
               "Kd projection", True, of="nnpid-ac", options=_paper_literal),
    Registered("nnpid-ac-td", "a learned critic: a quadratic action-state value in (e, d, u) "
               "updated by TD(0), whose minimising command the actor is pulled to (tuned, "
               "same budget)", True, of="nnpid-ac", options=_td_critic, search=_TD,
               search_fixed={**_PROJECTION, "critic": "td"}),
    Registered("nnpid-ac-hdp", "the HDP reading: a quadratic state value V(e, d) learned at "
               "10-20 ms decision instants, the actor pulled to the minimiser of the control "
               "cost plus the discounted value at the points' one-step successors (tuned, "
               "same budget)", True, of="nnpid-ac", options=_hdp_critic, search=_HDP,
               search_fixed={**_PROJECTION, "critic": "hdp"}),
    Registered("nnpid-ac-pid-init", "warm-started at the paper's PID gains (init='pid') "
               "instead of random weights", False, of="nnpid-ac",
               options=_fixed({"init": "pid"})),
    Registered("ckf-nnpid-pid-init", "Hybrid CKF-NNPID warm-started at the paper's PID gains "
               "(init='pid')", False, of="ckf-nnpid", options=_fixed({"init": "pid"})),
    Registered("nnpid-ac-stroud", "NNPID-AC with the positive Stroud 5-3 rule (ablation)",
               True, _NNPIDAC, _stroud),
    Registered("pid-search", "discrete PID, gains found by the tuner (nnpid-cosim tune)",
               False, _PID, _pid_search, search=_PID_GAINS, search_base="pid"),
    Registered("computed-torque", "computed torque: nominal-model inverse dynamics + PD",
               False, "nnpid_cosim.controllers.computed_torque:ComputedTorque",
               _baseline("computed-torque"),
               search=(Parameter("omega_n", 2.0, 40.0, "rad/s", "natural frequency, every "
                                 "joint"),
                       Parameter("zeta", 0.5, 2.0, "1", "damping ratio, every joint"),
                       _VELOCITY_FILTER)),
    Registered("lqr-i", "LQR with integral action on the arm linearised at q_ref", False,
               "nnpid_cosim.controllers.lqr_i:LQRI", _baseline("lqr-i"),
               search=(Parameter("angle_tolerance", 1e-3, 0.5, "rad", "Bryson angle error "
                                 "e_max"),
                       Parameter("integral_tolerance", 1e-5, 0.1, "rad s",
                                 "Bryson integral error z_max"),
                       _VELOCITY_FILTER)),
    Registered("nmpc", "constrained nonlinear MPC of the nominal arm (20 ms, 0.3 s horizon)",
               False, "nnpid_cosim.controllers.nmpc:NMPC", _baseline("nmpc")),
)  # fmt: skip

#: the order in which ``nnpid-cosim tune --controller all`` tunes (and lists) the spaces
TUNING_ORDER: tuple[str, ...] = ("pid-search", "nnpid", "ckf-nnpid", "nnpid-ac", "nnpid-ac-td",
                                 "nnpid-ac-hdp", "computed-torque", "lqr-i")  # fmt: skip

#: retired name -> the registered name that replaces it (refused with that name)
RETIRED: dict[str, str] = {"nnpid-ac-stroud53": "nnpid-ac-stroud"}

_BY_NAME: dict[str, Registered] = {e.name: e for e in REGISTRY}


def controller_names() -> tuple[str, ...]:
    """The registered controllers, in registry order."""
    return tuple(e.name for e in REGISTRY if not e.is_variant)


def variant_names() -> tuple[str, ...]:
    """The registered variants, in registry order."""
    return tuple(e.name for e in REGISTRY if e.is_variant)


def unknown_name(name: object, accepted: tuple[str, ...], kind: str = "controller") -> str:
    """The message for a name that is not in ``accepted`` (a retired one names its successor)."""
    if isinstance(name, str) and name in RETIRED:
        new = RETIRED[name]
        return (f"{kind} {name!r} was retired: it was the same configuration as the "
                f"registered controller {new!r} (NNPID-AC with the positive Stroud 5-3 rule); "
                f"use {new!r}")  # fmt: skip
    return choice_message(kind, name, accepted, quote=True)


def entry(name: str) -> Registered:
    """The entry of a registered controller or variant; a ``ValueError`` lists the names."""
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(unknown_name(name, tuple(_BY_NAME), "controller or variant")) from None


@functools.cache
def _load(path: str) -> type:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


def controller_class(name: str) -> type:
    """The class a registered controller or variant is built from."""
    e = entry(name)
    return _load(entry(e.of).cls if e.is_variant else e.cls)


def stored_settings(name: str) -> dict:
    """The stored keyword arguments of a controller, or of a variant (its controller's with
    the variant's replacements)."""
    e = entry(name)
    if e.is_variant:
        return {**entry(e.of).settings(), **e.options()}
    return e.settings()


def make_controller(name: str, seed: int | str | None = None, *, registered: bool = True,
                    **overrides: Any):  # fmt: skip
    """A fresh registered controller or variant (see
    :func:`nnpid_cosim.controllers.make_controller`, which is this function).

    ``registered=False`` starts from the class defaults instead of the stored settings (what
    the tuner searches from, so that a tuning run does not depend on the record it replaces).
    """
    e = _BY_NAME.get(name) if isinstance(name, str) else None
    if e is None:
        raise ValueError(unknown_name(name, controller_names()))
    kwargs = stored_settings(name) if registered else {}
    kwargs.update(overrides)
    return controller_class(name)(seed=seed, **kwargs)


def controllers_view() -> dict[str, tuple[type, str]]:
    """``name -> (class, description)`` of the controllers (``CONTROLLERS``)."""
    return {e.name: (_load(e.cls), e.description) for e in REGISTRY if not e.is_variant}


def variants_view() -> dict[str, Variant]:
    """``name -> Variant`` of the variants (``ablations.VARIANTS``)."""
    return {e.name: Variant(e.name, e.of, e.options(), e.description)
            for e in REGISTRY if e.is_variant}  # fmt: skip


def search_spaces_view() -> dict[str, SearchSpace]:
    """``name -> SearchSpace`` of the tuned names, in :data:`TUNING_ORDER`
    (``tuning.SEARCH_SPACES``)."""
    spaces = {e.name: space for e in REGISTRY if (space := e.search_space()) is not None}
    if set(spaces) != set(TUNING_ORDER):
        raise RuntimeError(f"TUNING_ORDER {TUNING_ORDER} is not the tuned names {sorted(spaces)}")
    return {name: spaces[name] for name in TUNING_ORDER}


@functools.cache
def _law_params(name: str, registered: bool, fixed: tuple) -> dict[str, tuple[float, float, str]]:
    from .laws import law_spec

    ctrl = make_controller(name, seed=0, registered=registered, backend="casadi", **dict(fixed))
    return {q.name: (q.lower, q.upper, q.unit) for q in law_spec(ctrl).params}


def setting_units(name: str) -> dict[str, str]:
    """The unit of each numeric setting of the law of the registered ``name`` (with its
    stored settings): ``{setting: unit}``, e.g. ``{"kp": "V/rad", ...}``. Empty for a
    controller without a law (a class of your own)."""
    from .base import JointController

    if not issubclass(controller_class(name), JointController):
        return {}
    return {k: unit for k, (_, _, unit) in _law_params(name, True, ()).items()}


def law_bounds(name: str, **settings: Any) -> dict[str, tuple[float, float]]:
    """The bounds the law of ``name`` (class defaults with ``settings``) declares for each
    of its numeric settings: ``{setting: (lower, upper)}`` (a per-joint gain once).
    Empty for a controller without a law (a class of your own)."""
    from .base import JointController

    if not issubclass(controller_class(name), JointController):
        return {}
    params = _law_params(name, False, tuple(sorted(settings.items())))
    return {k: (lower, upper) for k, (lower, upper, _) in params.items()}


def hard_limits(space: SearchSpace, parameter: Parameter) -> tuple[float, float]:
    """The limits widening never passes for ``parameter`` of ``space``: ``(low, high)``.

    A limit the parameter states; else the bound the law of ``space.base`` declares for it
    (built with ``space.fixed`` and the space's lower bounds,
    :func:`law_bounds`; on a log scale never below 0);
    else 0 and inf for a setting that is no entry of the law.
    """
    if parameter.hard_low is not None and parameter.hard_high is not None:
        return parameter.hard_low, parameter.hard_high
    trial = {p.name: p.low if isinstance(p, Parameter) else p.choices[0] for p in space.parameters}
    law = law_bounds(space.base, **space.fixed, **trial).get(parameter.name, (0.0, math.inf))
    law_low = max(law[0], 0.0) if parameter.log else law[0]  # a log scale stays above 0
    low = law_low if parameter.hard_low is None else parameter.hard_low
    high = law[1] if parameter.hard_high is None else parameter.hard_high
    return low, high
