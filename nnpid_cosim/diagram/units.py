"""Units on the wires: spellings, inheritance through generic blocks, and the check.

Three kinds of port unit:

- a physical unit (``"rad"``, ``"V"``, ``"N m"``): the port carries that unit;
- ``"1"``: dimensionless, or not declared (the default of a source). A ``"1"`` input takes
  any signal (a generic sink), but a ``"1"`` output may not drive a physical input: that is
  how a reference written in degrees without a unit once drove the arm 90 deg off;
- ``""`` (:data:`~nnpid_cosim.blocks.base.INHERITED`): the port takes its unit from the
  wire. An inherited input has the unit of the output driving it; an inherited output has
  the common unit of the block's inherited inputs (a Sum, a Saturation, a UnitDelay, a
  Gain without units). Inputs of different units into one such block are an error.

Spellings are normalised before comparison: ``"N m"``, ``"N.m"``, ``"N*m"`` and ``"Nm"`` are
one unit (read as ``N*m``), as are ``"m/s2"`` and ``"m/s^2"``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from ..blocks.unit_table import UNIT_CONVERSIONS, conversion_factor, unit_key

__all__ = [
    "UNIT_CONVERSIONS",
    "conversion_factor",
    "conversion_hint",
    "same_unit",
    "unit_key",
    "unit_problem",
]


def same_unit(a: str, b: str) -> bool:
    """Whether two spellings name one unit."""
    return unit_key(a) == unit_key(b)


def conversion_hint(src: str, dst: str) -> str:
    """The Gain that converts ``src`` into ``dst``, or a general hint when none is known."""
    k = conversion_factor(src, dst)
    if k is None:
        return "convert with a Gain whose input_unit and output_unit say so"
    return (
        f"convert with UnitConversion({src!r}, {dst!r}) or Gain({k!r}, input_unit={src!r}, "
        f'output_unit={dst!r}); in a diagram file: type = "UnitConversion", from_unit = '
        f'"{src}", to_unit = "{dst}"'
    )


def unit_problem(
    connection: str,
    source: str,
    src_unit: str,
    destination: str,
    dst_unit: str,
    origin: str | None = None,
) -> str | None:
    """Why ``src_unit`` may not drive an input in ``dst_unit``, or None when it may.

    ``origin`` names the output an inherited unit came from (``"ref.y"``), for the message.
    """
    if dst_unit in ("", "1") or same_unit(src_unit, dst_unit):
        return None
    if src_unit in ("", "1"):
        via = f", passed on from '{origin}'" if origin and origin != source else ""
        return (
            f"connection '{connection}': output '{source}' has no declared unit (\"1\"{via}) but "
            f"input '{destination}' expects {dst_unit}; declare the unit where the signal is "
            f'made (unit="{dst_unit}" on the source block, unit = "{dst_unit}" in a diagram '
            "file), or convert it with a Gain if it is in another unit"
        )
    return (
        f"connection '{connection}': unit mismatch, output '{source}' is in {src_unit} but "
        f"input '{destination}' expects {dst_unit} ({conversion_hint(src_unit, dst_unit)})"
    )


def infer_units(
    blocks: Sequence[str],
    declared_out: Mapping[tuple[str, str], str],
    declared_in: Mapping[tuple[str, str], str],
    drivers: Mapping[tuple[str, str], tuple[str, str]],
    problem: Callable[[str], None],
    origin: dict[tuple[str, str], tuple[str, str]] | None = None,
) -> dict[tuple[str, str], str]:
    """Effective unit of every output port ``(block, port)``.

    Parameters
    ----------
    blocks : sequence of str
        Block names.
    declared_out, declared_in : mapping (block, port) -> unit
        Declared units of every output and input port (``""`` = inherited).
    drivers : mapping (block, input port) -> (block, output port)
        Which output drives each connected input.
    problem : callable
        Called with a message for every block whose inherited inputs disagree.
    origin : dict, optional
        Filled with ``(block, port) -> (block, port)``: the declared output an inherited
        output's unit came from.

    Returns
    -------
    dict
        ``(block, port) -> unit``; an inherited output that nothing resolves (a loop of
        inherited blocks without a declared unit) is ``"1"``.
    """
    units = dict(declared_out)
    inherited_ins: dict[str, list[str]] = {b: [] for b in blocks}
    for (b, p), u in declared_in.items():
        if u == "":
            inherited_ins[b].append(p)
    pending = [key for key, u in units.items() if u == ""]
    for _ in range(len(blocks) + 1):
        changed = False
        for key in pending:
            if units[key] != "":
                continue
            b = key[0]
            seen = []
            for p in inherited_ins[b]:
                d = drivers.get((b, p))
                if d is not None and units.get(d, "") != "":
                    seen.append((p, units[d]))
            if seen:
                p, units[key] = next(((p, u) for p, u in seen if u != "1"), seen[0])
                d = drivers[(b, p)]
                if origin is not None:
                    origin[key] = origin.get(d, d)
                changed = True
        if not changed:
            break
    reported = set()
    for b in blocks:
        seen = []
        for p in inherited_ins[b]:
            d = drivers.get((b, p))
            if d is not None and units.get(d, "") != "":
                seen.append((p, units[d]))
        kinds = {unit_key(u) for _, u in seen}
        if len(kinds) > 1 and kinds != {"1"} and b not in reported:
            reported.add(b)
            listed = ", ".join(f"{p} in {u}" for p, u in seen)
            problem(
                f"block {b!r}: its inputs carry different units ({listed}); it passes one "
                'unit through, so declare the unit of an undeclared ("1") source, convert '
                "the odd one with a Gain, or declare the block's unit"
            )
    return {k: (u or "1") for k, u in units.items()}
