"""Variants of one diagram: ``{"block.setting": value}`` applied to its blocks, and undone.

A variant changes numbers, never the diagram's structure: the seed of a controller (the
initial weights it draws), a controller's scalar numeric setting that is a parameter of its
control law (``"ctl.kappa"``), a parameter of the arm (``"arm.payload"`` kg, or any field of
:class:`~nnpid_cosim.plants.ArmParameters` in its unit), the value of a
:class:`~nnpid_cosim.blocks.Constant` (``"ref.value"``, same width), the seed of a
:class:`~nnpid_cosim.blocks.MeasurementNoise` (``"sensor.seed"``), or a setting of a block
of your own that overrides :meth:`~nnpid_cosim.blocks.base.Block.set_setting` (it raises
ValueError for what it refuses; :attr:`~nnpid_cosim.blocks.base.Block.settings` lists what
it takes). :meth:`Diagram.apply <nnpid_cosim.diagram.Diagram.apply>` applies one and returns
the variant that undoes it; :meth:`Diagram.run_batch <nnpid_cosim.diagram.Diagram.run_batch>`
runs many.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ..blocks.base import Block
from ..errors import accepted_text
from .errors import DiagramError

__all__ = ["Variant", "accepted_settings", "apply_variant", "check_variants"]

#: ``{"block.setting": value}``
Variant = Mapping[str, Any]


#: a controller's settings that set its structure, not numbers: the sample period ``ts`` (s)
#: sets its ticks
_STRUCTURAL = {"ts"}


def _law_scalars(block: Any) -> list[str]:
    """The controller's float attributes that are parameters of its law, by name."""
    from nnpid_cosim.controllers.laws import law_of

    names = {q.name for q in law_of(block).parameters} - _STRUCTURAL
    return sorted(n for n in names if isinstance(getattr(block, n, None), float))


def accepted_settings(block: Block) -> list[str]:
    """The settings a variant may change on ``block`` (empty: none)."""
    from nnpid_cosim.blocks import Constant, MeasurementNoise
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers.base import JointController
    from nnpid_cosim.plants.parameters import PARAMETER_NAMES

    if block.takes_settings():
        return list(block.settings)
    if isinstance(block, JointController):
        return ["seed", *_law_scalars(block)]
    if isinstance(block, ArmPlantBlock):
        return list(PARAMETER_NAMES)
    if isinstance(block, Constant):
        return ["value"]
    if isinstance(block, MeasurementNoise):
        return ["seed"]
    return []


def _quick_accept(block: Block, setting: str) -> bool:
    """Whether ``setting`` is accepted without building the block's law: a seed of a
    controller, and any setting of a block with its own ``set_setting``."""
    from nnpid_cosim.controllers.base import JointController

    if block.takes_settings():
        return True
    return setting == "seed" and isinstance(block, JointController)


def _current(block: Block, setting: str) -> Any:
    """The value of ``setting`` now (what undoes a change of it)."""
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    if isinstance(block, ArmPlantBlock):
        return getattr(block.params, setting)
    return block.get_setting(setting)


def _set(block: Block, setting: str, value: Any, label: str) -> None:
    from nnpid_cosim.blocks import Constant, MeasurementNoise
    from nnpid_cosim.blocks.arm import ArmPlantBlock
    from nnpid_cosim.controllers.base import JointController

    if block.takes_settings():
        block.set_setting(setting, value)
    elif isinstance(block, JointController):
        if setting == "seed":
            block.seed = _seed(value, label)
        else:
            setattr(block, setting, _finite(value, label))
            _refresh_law(block)
    elif isinstance(block, ArmPlantBlock):
        number = _finite(value, label)
        try:
            block.params = block.params.replace(**{setting: number})
        except ValueError as exc:
            raise ValueError(f"{label}: {exc}") from None
        block._plants.clear()  # the plants are built from the parameters
        block._stepper = None
        block._payload = block.params.payload
    elif isinstance(block, Constant):
        new = np.asarray(value, dtype=float).reshape(-1)
        if new.size == 1 and block.value.size > 1:
            new = np.full(block.value.size, float(new[0]))
        if new.shape != block.value.shape or not np.all(np.isfinite(new)):
            raise ValueError(
                f"{label}: expected {block.value.size} finite value(s) (the port's width), "
                f"got {value!r}"
            )
        block.value[:] = new  # in place: the block's outputs are views of it
    elif isinstance(block, MeasurementNoise):
        block.seed = _seed(value, label)  # initialize() draws from it


def _seed(value: Any, label: str) -> int:
    """The seed a block uses for ``value`` (:func:`nnpid_cosim.seeds.resolve_seed`)."""
    from nnpid_cosim.seeds import resolve_seed

    try:
        return resolve_seed(value)
    except ValueError as exc:
        raise ValueError(f"{label}: {exc}") from None


def _refresh_law(block: Any) -> None:
    """Write the law's parameters into the controller's compiled runner, in place (its
    buffers stay the ones the accelerated mode's state setter holds)."""
    from nnpid_cosim.controllers.laws import law_of

    if block._runner is not None:  # a JointController: None with the numpy backend
        block.law = law_of(block)
        block._runner.inputs[3][:] = block.law.parameter_values


def _finite(value: Any, label: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if isinstance(value, bool) or not np.isfinite(number):
        raise ValueError(f"{label}: expected a finite number, got {value!r}")
    return number


def _split(key: Any, blocks: Mapping[str, Block]) -> tuple[str, str]:
    if not isinstance(key, str) or "." not in key:
        raise DiagramError(
            [f"variant key {key!r}: expected 'block.setting' (for example 'ctl.seed')"]
        )
    name, setting = key.rsplit(".", 1)
    if name not in blocks:
        raise DiagramError(
            [f"variant key {key!r}: no block {name!r}; blocks: " + ", ".join(blocks)]
        )
    return name, setting


def check_variants(blocks: Mapping[str, Block], variants: Any) -> list[dict[str, Any]]:
    """The variants as a list of dicts, every key checked (DiagramError listing the bad ones:
    the block, the setting and what the block accepts). Values are checked when applied."""
    if isinstance(variants, Mapping) or not isinstance(variants, Iterable):
        raise DiagramError(
            [f"variants: expected a list of dicts {{'block.setting': value}}, got {variants!r}"]
        )
    out, problems = [], []
    for i, variant in enumerate(variants):
        if not isinstance(variant, Mapping):
            problems.append(f"variant {i}: expected a dict {{'block.setting': value}}, "
                            f"got {variant!r}")  # fmt: skip
            continue
        for key in variant:
            try:
                name, setting = _split(key, blocks)
            except DiagramError as exc:
                problems.append(f"variant {i}: {exc}")
                continue
            if _quick_accept(blocks[name], setting):
                continue
            accepted = accepted_settings(blocks[name])
            if setting not in accepted:
                kind = type(blocks[name]).__name__
                problems.append(
                    f"variant {i}: {kind} {name!r} has no setting {setting!r} a variant may "
                    "change; " + accepted_text(accepted, empty="none (its structure only)")
                )
        out.append(dict(variant))
    if problems:
        raise DiagramError(problems)
    return out


def apply_variant(blocks: Mapping[str, Block], variant: Variant) -> dict[str, Any]:
    """Apply ``variant`` to ``blocks``; return the variant that undoes it.

    Raises
    ------
    DiagramError
        For a key naming no block or no accepted setting, or a value that is refused
        (the change is then undone, nothing is left half applied).
    """
    check_variants(blocks, [variant])
    undo: dict[str, Any] = {}
    try:
        for key, value in variant.items():
            name, setting = _split(key, blocks)
            block = blocks[name]
            previous = _current(block, setting)
            _set(block, setting, value, f"variant {key!r}")
            undo.setdefault(key, previous)
    except ValueError as exc:
        for key, value in reversed(list(undo.items())):
            name, setting = _split(key, blocks)
            _set(blocks[name], setting, value, key)
        raise DiagramError([str(exc)]) from exc
    return undo
