"""Block types for diagram files: the :class:`BlockRegistry` and :data:`default_registry`.

A diagram file names a block by type (``type = "Gain"``); the registry maps the type name to a
factory (a block class, or any callable returning a block) whose keyword parameters are the
keys the file may give. :data:`default_registry` knows the block library of
:mod:`nnpid_cosim.blocks`, ``Subsystem``, and the registered controllers through
``type = "Controller"`` (see :mod:`nnpid_cosim.blocks.controller`); anything else is added
with :func:`register_block`.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from nnpid_cosim.blocks.base import Block

__all__ = ["BlockRegistry", "default_registry", "register_block"]


@dataclass(frozen=True)
class _Registration:
    target: Callable[..., Block] | str  # a factory or "module:attribute", imported lazily
    path_parameters: tuple[str, ...] = ()
    # the accepted keys when they depend on the values (Controller: on its name), as a
    # "module:attribute" taking the given parameters and returning an inspect.Signature
    signature: str | None = None


class BlockRegistry:
    """Block type names (as written in diagram files) mapped to factories.

    A factory is a block class or any callable returning a :class:`~nnpid_cosim.blocks.Block`;
    its keyword parameters are the keys a diagram file may give. A factory may be registered
    as a string ``"package.module:attribute"``, imported only when a diagram uses it.
    """

    def __init__(self) -> None:
        self._entries: dict[str, _Registration] = {}
        self._hints: dict[str, str] = {}
        self._providers: list[str] = []
        self._provider_errors: dict[str, str] = {}

    def register(
        self,
        name: str,
        factory: Callable[..., Block] | str,
        *,
        path_parameters: Sequence[str] = (),
        replace: bool = False,
        signature: str | None = None,
    ) -> None:
        """Register ``factory`` under the type name ``name``.

        Parameters
        ----------
        name : str
            Type name used in diagram files (``type = "PID"``).
        factory : callable or str
            A block class, a function returning a block, or ``"module:attribute"``.
        path_parameters : sequence of str
            Parameters holding file paths, resolved relative to the diagram file.
        replace : bool
            Allow replacing an existing registration (otherwise an error).
        signature : str, optional
            ``"module:attribute"`` of a function ``(params) -> inspect.Signature`` giving the
            accepted keys when they depend on the given values (``Controller``'s on its
            ``name``); default: the factory's own signature.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"block type name must be a non-empty string, got {name!r}")
        if isinstance(factory, str):
            if ":" not in factory:
                raise ValueError(f"lazy factory must be 'module:attribute', got {factory!r}")
        elif not callable(factory):
            raise TypeError(f"factory for {name!r} must be callable, got {factory!r}")
        if name in self._entries and not replace:
            existing = self._entries[name].target
            if existing is factory or existing == factory:
                return
            raise ValueError(f"block type {name!r} is already registered (to {existing!r})")
        self._entries[name] = _Registration(factory, tuple(path_parameters), signature)

    def hint(self, name: str, text: str) -> None:
        """Say ``text`` when a file uses the unregistered type ``name`` (a likely mix-up)."""
        self._hints[name] = text

    def add_provider(self, module: str) -> None:
        """Import ``module`` (which calls :meth:`register`) when an unknown type is looked up."""
        if module not in self._providers:
            self._providers.append(module)

    def _load_providers(self) -> None:
        for module in self._providers:
            if module in self._provider_errors or module in sys.modules:
                continue
            try:
                importlib.import_module(module)
            except Exception as exc:  # noqa: BLE001 - reported with the unknown type
                self._provider_errors[module] = f"{type(exc).__name__}: {exc}"

    def names(self) -> list[str]:
        """Every registered type name, sorted (providers are imported first)."""
        self._load_providers()
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        if name not in self._entries:
            self._load_providers()
        return name in self._entries

    def get(self, name: str) -> tuple[Callable[..., Block], tuple[str, ...]]:
        """Return ``(factory, path_parameters)`` for ``name``; KeyError listing the names."""
        if name not in self:
            hint = "".join(
                f" (provider {m} failed to import: {e})" for m, e in self._provider_errors.items()
            )
            if name in self._hints:
                hint = self._hints[name]
                raise KeyError(f"block type {name!r} is not a diagram-file type: {hint}")
            raise KeyError(
                f"unknown block type {name!r}; accepted types: {', '.join(self.names())}{hint}"
            )
        entry = self._entries[name]
        target = entry.target
        if isinstance(target, str):
            module, attr = target.split(":", 1)
            target = getattr(importlib.import_module(module), attr)
            self._entries[name] = entry = _Registration(
                target, entry.path_parameters, entry.signature
            )
        return target, entry.path_parameters

    def signature_for(self, name: str, params: Mapping[str, Any]) -> Callable[..., Any] | None:
        """A stand-in whose signature lists the keys ``name`` accepts given ``params``, or
        None when the factory's own signature says it. Raises ValueError for bad values
        that decide the keys (an unknown controller name)."""
        entry = self._entries.get(name)
        if entry is None or entry.signature is None:
            return None
        module, attr = entry.signature.split(":", 1)
        signature = getattr(importlib.import_module(module), attr)(params)

        def stand_in(*args: Any, **kwargs: Any) -> None:  # pragma: no cover - never called
            return None

        stand_in.__signature__ = signature  # type: ignore[attr-defined]
        return stand_in


def _builtin_registry() -> BlockRegistry:
    from nnpid_cosim import blocks

    registry = BlockRegistry()
    for cls in (
        blocks.Constant,
        blocks.Step,
        blocks.Pulse,
        blocks.TorquePulse,
        blocks.Gain,
        blocks.UnitConversion,
        blocks.Sum,
        blocks.Saturation,
        blocks.UnitDelay,
        blocks.MeasurementNoise,
        blocks.Drive,
        blocks.Recorder,
        blocks.SensorDropout,
        blocks.StuckActuator,
        blocks.PayloadChange,
        blocks.Mux,
        blocks.Demux,
        blocks.Selector,
        blocks.Sine,
        blocks.Ramp,
        blocks.Chirp,
        blocks.RepeatingSequence,
        blocks.SineReference,
        blocks.QuinticReference,
    ):
        registry.register(cls.__name__, cls)
    registry.register(
        "FromFile", "nnpid_cosim.blocks.from_file:FromFile", path_parameters=("path",)
    )
    registry.register("LinearPlant", blocks.LinearPlant.from_data)
    # built by the loader from inline blocks or a file (nnpid_cosim.files.diagram_file)
    registry.register("Subsystem", "nnpid_cosim.diagram:Subsystem")
    registry.register("SSP", "nnpid_cosim.diagram.ssp:from_ssp")
    registry.register("FMUBlock", "nnpid_cosim.blocks.fmu:FMUBlock", path_parameters=("path",))
    registry.register("ArmPlantBlock", "nnpid_cosim.blocks.arm:ArmPlantBlock")
    # the controllers (nnpid_cosim.controllers), imported on first use, one way only:
    # type = "Controller", name = "pid" | "nnpid-ac" | ..., seed, and single settings by key
    registry.register(
        "Controller",
        "nnpid_cosim.blocks.controller:Controller",
        signature="nnpid_cosim.files.block_registry:_controller_signature",
    )
    for cls_name, names in (
        ("PID", '"pid" or "pid-tuned"'),
        ("GradientNNPID", '"nnpid"'),
        ("HybridCKFNNPID", '"ckf-nnpid"'),
        ("NNPIDAC", '"nnpid-ac" or "nnpid-ac-stroud"'),
    ):
        registry.hint(
            cls_name,
            f'write type = "Controller" with name = {names} (the registered settings; the '
            "class alone would silently take its defaults), and override single settings by "
            "key (kappa = 10.0)",
        )
    registry.add_provider("nnpid_cosim.controllers")
    return registry


def _controller_signature(params: Mapping[str, Any]) -> inspect.Signature:
    """The keys ``type = "Controller"`` accepts: name, seed and the settings of ``name``."""
    from nnpid_cosim.blocks.controller import controller_settings_signature

    name = params.get("name")
    if name is None:
        raise ValueError('needs name = "..." (one of the registered controllers)')
    return controller_settings_signature(name)


#: The registry :func:`load_diagram` uses unless given another one.
default_registry: BlockRegistry = _builtin_registry()


def register_block(
    name: str,
    factory: Callable[..., Block] | str,
    *,
    path_parameters: Sequence[str] = (),
    replace: bool = False,
) -> None:
    """Register a block type in :data:`default_registry` (see :meth:`BlockRegistry.register`).

    Example: ``register_block("PID", PIDBlock)`` lets a diagram file say ``type = "PID"``.
    """
    default_registry.register(name, factory, path_parameters=path_parameters, replace=replace)
