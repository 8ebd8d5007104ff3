"""Saving: a diagram built in Python written as a diagram file (TOML).

:func:`diagram_to_toml` writes every block as ``[blocks.NAME]`` with its registered type and
the arguments it was made with (every :class:`~nnpid_cosim.blocks.Block` remembers its
constructor call, :attr:`~nnpid_cosim.blocks.Block.construction`), every connection as
``"a.y -> b.u"``, and subsystems as inline ``type = "Subsystem"`` tables. Loading the file
back (:func:`~nnpid_cosim.files.diagram_file.load_diagram`) builds the same blocks from the same
numbers: floats are written with ``repr``, which reads back to the identical float, so the
run is the same bit for bit.

A block that cannot be written is named in the error with the reason: its class is not
registered (a user's own block: register it with
:func:`~nnpid_cosim.files.diagram_file.register_block`), or it was made with a value a file cannot
hold (a Python object, a ``control.StateSpace`` given to a class other than LinearPlant).
Watches (Python callables) are not written; the file says so in a comment.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from nnpid_cosim.blocks.base import Block
from nnpid_cosim.diagram.watch import UNWATCHED
from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.files.block_registry import BlockRegistry, default_registry
from nnpid_cosim.seeds import block_seed

if TYPE_CHECKING:
    from nnpid_cosim.diagram import Diagram

__all__ = ["DiagramSaveError", "block_spec", "diagram_to_toml"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class DiagramSaveError(NnpidCosimError, ValueError):
    """A diagram cannot be written as a diagram file; the message names every block."""


class _Unwritable(NnpidCosimError):
    """A value or block that a diagram file cannot hold (turned into DiagramSaveError)."""


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v: Any) -> str:
    """A TOML value for ``v`` (numbers exactly, via repr)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return repr(f) if math.isfinite(f) else ("nan" if f != f else ("inf" if f > 0 else "-inf"))
    if isinstance(v, (str, Path)):
        return json.dumps(str(v), ensure_ascii=False)
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return _value({f.name: getattr(v, f.name) for f in dataclasses.fields(v)})
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise _Unwritable(f"a {type(v).__name__} ({v!r:.60}) cannot be written to a file")


def _registered_name(cls: type, registry: BlockRegistry) -> str | None:
    """The type name registered for the class ``cls`` itself (not for a factory function)."""
    for name in registry.names():
        target = registry._entries[name].target
        if isinstance(target, str):
            module = target.split(":", 1)[0]
            if module not in sys.modules:
                continue  # never imported, so no block of it exists
            target = registry.get(name)[0]
        if target is cls:
            return name
    return None


def _controller_spec(block: Block, cls: type, args: tuple, kwargs: dict) -> tuple[str, dict]:
    """A controller made from its class (``make_controller``, ``NNPIDAC(...)``) as a
    ``type = "Controller"`` block: the first registered name of its class, the arguments it
    was given, and the class defaults where that name's stored settings differ."""
    from nnpid_cosim.blocks.controller import _class_keywords
    from nnpid_cosim.controllers import CONTROLLERS, controller_settings

    name = next((n for n, (c, _) in CONTROLLERS.items() if c is cls), None)
    if name is None:
        raise _Unwritable(f"{cls.__name__} is not one of the registered controllers")
    given = _arguments(cls, args, kwargs)
    keywords = _class_keywords(cls)
    params: dict[str, Any] = {"name": name}
    seed = given.pop("seed", None)
    if seed is not None:
        params["seed"] = seed
    params.update(given)
    for k, value in controller_settings(name).items():
        if k in given:
            if _same(given[k], value):
                del params[k]  # the stored setting itself: no need to repeat it
            continue
        default = keywords[k].default  # not given: the class default was used
        if default is None:
            raise _Unwritable(f"its setting {k!r} is None, which a file cannot say")
        params[k] = default
    return "Controller", params


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b))) and type(a) is type(b)
    except Exception:  # noqa: BLE001 - incomparable values are different
        return False


def block_spec(block: Block, registry: BlockRegistry | None = None) -> tuple[str, dict]:
    """``(type, parameters)`` that rebuild ``block`` from a diagram file.

    A block may say it itself with a method ``diagram_spec() -> (type, parameters)``;
    otherwise its constructor call is looked up in the registry by class. A random block's
    ``seed`` is the seed it used (:func:`nnpid_cosim.seeds.block_seed`): a block made with
    ``seed="random"`` or without a seed is written with its drawn or default seed, so the
    file gives the same run.
    """
    registry = default_registry if registry is None else registry
    own = getattr(block, "diagram_spec", None)
    if callable(own):
        return own()
    name, params = _constructor_spec(block, registry)
    seed = block_seed(block)
    if seed is not None:  # the seed the block used (a drawn one too), not "random" or None
        params["seed"] = seed
    return name, params


def _constructor_spec(block: Block, registry: BlockRegistry) -> tuple[str, dict]:
    call = block.construction
    if call is None:
        raise _Unwritable("it records no constructor call")
    cls, args, kwargs = call
    name = _registered_name(cls, registry)
    if name is None:
        if getattr(cls, "__module__", "").startswith("nnpid_cosim.controllers"):
            return _controller_spec(block, cls, args, kwargs)
        raise _Unwritable(
            f"its class {cls.__qualname__} is not registered; register it with "
            f'nnpid_cosim.files.diagram_file.register_block("{cls.__name__}", {cls.__name__}) (its '
            "keyword parameters become the file's keys)"
        )
    return name, _arguments(cls, args, kwargs)


def _arguments(cls: type, args: tuple, kwargs: dict) -> dict[str, Any]:
    """The constructor call ``cls(*args, **kwargs)`` as keyword arguments."""
    signature = inspect.signature(cls)
    params: dict[str, Any] = {}
    for k, v in signature.bind(*args, **kwargs).arguments.items():
        kind = signature.parameters[k].kind
        params.update(v if kind is inspect.Parameter.VAR_KEYWORD else {k: v})
    return params


def _relative_paths(type_name: str, params: dict, registry: BlockRegistry, base: Path | None):
    """``params`` with the block type's path parameters (an FMU's ``path``) written relative
    to ``base``, the folder of the saved file (the loader resolves them from there)."""
    if base is None or type_name not in registry:
        return params
    _, path_params = registry.get(type_name)
    out = dict(params)
    for p in path_params:
        if isinstance(out.get(p), (str, Path)):
            target = Path(out[p]).expanduser().resolve()
            out[p] = Path(os.path.relpath(target, base.resolve())).as_posix()
    return out


def _unwatched(diagram: Diagram, name: str) -> bool:
    """Whether ``name`` was added with ``watch=False``."""
    return any(c is UNWATCHED for c in diagram._watches.get(name, ()))


def _block_lines(
    name: str, table: str, block: Block, registry, out: list, problems: list, base: Path | None,
    unwatched: bool = False,
):  # fmt: skip
    from nnpid_cosim.diagram import Subsystem

    if isinstance(block, Subsystem):
        inputs = {p: [f"{b}.{q}" for b, q in ends] for p, ends in block.input_map.items()}
        inputs = {p: v[0] if len(v) == 1 else v for p, v in inputs.items()}
        outputs = {p: f"{b}.{q}" for p, (b, q) in block.output_map.items()}
        out += [f"\n[blocks.{table}]", 'type = "Subsystem"']
        out.append(f"inputs = {_value(inputs)}")
        out.append(f"outputs = {_value(outputs)}")
        out.append(f"connections = {_value([str(c) for c in block.inner.connections])}")
        for inner_name, inner in block.inner.blocks.items():
            _block_lines(f"{name}.{inner_name}", f"{table}.blocks.{inner_name}", inner, registry,
                         out, problems, base, _unwatched(block.inner, inner_name))  # fmt: skip
        return
    try:
        type_name, params = block_spec(block, registry)
        params = _relative_paths(type_name, params, registry, base)
        lines = [f"{_key(k)} = {_value(v)}" for k, v in params.items() if v is not None]
    except _Unwritable as exc:
        problems.append(f"block {name!r} ({type(block).__name__}) cannot be written: {exc}")
        return
    except TypeError as exc:  # a constructor call that does not bind (a changed signature)
        problems.append(f"block {name!r} ({type(block).__name__}) cannot be written: {exc}")
        return
    out += [f"\n[blocks.{table}]", f"type = {_value(type_name)}", *lines]
    if unwatched:
        out.append("watch = false")


def diagram_to_toml(
    diagram: Diagram,
    *,
    t_end: float,
    record: list[str] | None = None,
    description: str = "",
    registry: BlockRegistry | None = None,
    mode: str | None = None,
    base: str | Path | None = None,
    layout: Mapping[str, Sequence[float]] | None = None,
) -> str:
    """The diagram file text of ``diagram`` (see the module docstring).

    Parameters
    ----------
    diagram : Diagram
        The diagram.
    t_end : float
        ``[run] t_end`` (s).
    record : list of str, optional
        ``[run] record``.
    description : str
        The file's description.
    registry : BlockRegistry, optional
        Where block types are looked up (default :data:`default_registry`).
    mode : {"normal", "accelerated"}, optional
        ``[run] mode``; default: not written (the file runs in ``"auto"`` mode).
    base : path-like, optional
        The folder the file will be saved in: file paths (an FMU's) are written relative to
        it, as the loader reads them. Default None: written as given.
    layout : mapping of str to (x, y), optional
        ``[layout]``: the position of each block on the studio's canvas (pixels), written
        last (``"sub.g"`` for a block inside a subsystem); the runners ignore it.

    Raises
    ------
    DiagramSaveError
        Naming every block that cannot be written, and why.
    """
    registry = default_registry if registry is None else registry
    base = None if base is None else Path(base)
    out = [f"description = {_value(description)}"]
    out.append("connections = [")
    out += [f"    {_value(str(c))}," for c in diagram.connections]
    out.append("]")
    watched = ", ".join(
        repr(n) for n, checks in diagram._watches.items() if any(c is not UNWATCHED for c in checks)
    )
    if watched:
        out.append(f"# not written: the watches on {watched} (Python callables)")
    out += ["", "[run]", f"step = {_value(diagram.step)}", f"t0 = {_value(diagram.t0)}",
            f"t_end = {_value(float(t_end))}"]  # fmt: skip
    if record is not None:
        out.append(f"record = {_value(list(record))}")
    if mode is not None:
        from nnpid_cosim.errors import check_run_mode

        check_run_mode(mode)
        out.append(f"mode = {_value(mode)}")
    problems: list[str] = []
    for name, block in diagram.blocks.items():
        _block_lines(name, name, block, registry, out, problems, base, _unwatched(diagram, name))
    if problems:
        raise DiagramSaveError("; ".join(problems))
    if layout:
        out += ["", "[layout]"]
        out += [f"{_key(n)} = {_value([float(v) for v in xy])}" for n, xy in layout.items()]
    return "\n".join(out) + "\n"
