"""``Controller``: one of the registered controllers as a block, with checked overrides.

The one way to put a controller of :mod:`nnpid_cosim.controllers` into a diagram (file or
Python) by name: ``Controller("nnpid-ac", seed=100)`` is a fresh :class:`NNPIDAC` with the
registered settings (``controllers.settings``); keyword arguments replace single settings
(``Controller("nnpid-ac", seed=100, kappa=10.0)``). A key that is not a setting of that
controller is refused with the list of the accepted ones, instead of a ``TypeError`` from
deep inside the class. The controller classes themselves (``NNPIDAC(...)``) take the class
defaults, which are not the registered settings; diagram files therefore name controllers
only through ``type = "Controller"``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from nnpid_cosim.errors import accepted_text

from .base import Block

__all__ = ["Controller", "controller_settings_signature"]


def _class_keywords(cls: type) -> dict[str, inspect.Parameter]:
    """Keyword parameters of ``cls`` and of the bases its ``**kwargs`` reach (MRO order)."""
    found: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        more = False
        for p in params:
            if p.name == "self" or p.kind is p.VAR_POSITIONAL:
                continue
            if p.kind is p.VAR_KEYWORD:
                more = True
            elif p.name not in found:
                found[p.name] = p.replace(kind=p.KEYWORD_ONLY)
        if not more:
            break
    return found


def _registry() -> tuple[dict, Callable[[Any], dict]]:
    from nnpid_cosim.controllers import CONTROLLERS, controller_settings

    return CONTROLLERS, controller_settings


def _check_name(name: object) -> None:
    """A ValueError for a name that is not a registered controller (the registry's message:
    the accepted names, or the replacement of a retired one)."""
    controllers, settings_of = _registry()
    if name not in controllers:
        settings_of(name)  # raises


def controller_settings_signature(name: str) -> inspect.Signature:
    """The signature ``(name, seed=None, *, <settings>)`` of ``Controller(name, ...)``.

    Defaults are the registered settings of ``name`` where it has them, the class defaults
    otherwise.
    """
    _check_name(name)
    controllers, settings_of = _registry()
    stored = settings_of(name)
    keywords = _class_keywords(controllers[name][0])
    keywords.pop("seed", None)
    params = [
        inspect.Parameter("name", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation="str"),
        inspect.Parameter(
            "seed",
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
            default=None,
            annotation="int | str | None",
        ),
    ]
    for key, p in keywords.items():
        params.append(p.replace(default=stored[key]) if key in stored else p)
    return inspect.Signature(params)


def Controller(name: str, seed: int | str | None = None, **settings: Any) -> Block:  # noqa: N802
    """A fresh registered controller ``name`` with its stored settings and ``settings``.

    Parameters
    ----------
    name : str
        One of :data:`nnpid_cosim.controllers.CONTROLLERS` ("pid", "pid-tuned", "nnpid",
        "ckf-nnpid", "nnpid-ac", "nnpid-ac-stroud").
    seed : int, None or "random"
        Seed of the controller's random initial weights: None (the default) is
        :data:`nnpid_cosim.constants.DEFAULT_SEED` (1000), ``"random"`` a drawn seed, kept
        as the block's ``seed`` (and so in ``result.seeds`` and ``to_toml``).
    **settings
        Keyword arguments of the controller's class replacing single stored settings
        (``ts`` s, ``kappa``, ``q``, ...); see :func:`controller_settings_signature`.

    Raises
    ------
    ValueError
        For an unknown name or a key that is not a setting of that controller (the message
        lists the accepted ones).
    """
    _check_name(name)
    controllers, settings_of = _registry()
    cls = controllers[name][0]
    accepted = [k for k in _class_keywords(cls) if k != "seed"]
    unknown = [k for k in settings if k not in accepted]
    if unknown:
        keys = ", ".join(repr(k) for k in unknown)
        raise ValueError(
            f"Controller {name!r} ({cls.__name__}): unknown "
            f"setting{'s' if len(unknown) > 1 else ''} {keys}; "
            + accepted_text(["name", "seed", *accepted])
        )
    return cls(seed=seed, **{**settings_of(name), **settings})
