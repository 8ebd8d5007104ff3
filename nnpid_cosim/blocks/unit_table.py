"""The units the checker knows: spellings of one unit, and the conversion factors.

Lives with the blocks (a ``Gain`` checks its factor against it, ``UnitConversion`` takes
its factor from it); :mod:`nnpid_cosim.diagram.units` re-exports it for the unit check.
"""

from __future__ import annotations

import math
import re

__all__ = ["UNIT_CONVERSIONS", "conversion_factor", "unit_key"]

#: Compound spellings without a separator that mean a product (``Nm`` is N*m, not nano-m).
_COMPOUNDS = {"Nm": "N.m", "Ws": "W.s", "Vs": "V.s", "As": "A.s", "kgm2": "kg.m2"}

#: Factor k with ``value_in_to = k * value_in_from`` for the conversions users meet.
UNIT_CONVERSIONS: dict[tuple[str, str], float] = {
    ("deg", "rad"): math.pi / 180.0,
    ("rad", "deg"): 180.0 / math.pi,
    ("deg/s", "rad/s"): math.pi / 180.0,
    ("rad/s", "deg/s"): 180.0 / math.pi,
    ("rpm", "rad/s"): 2.0 * math.pi / 60.0,
    ("rad/s", "rpm"): 60.0 / (2.0 * math.pi),
    ("ms", "s"): 1e-3,
    ("s", "ms"): 1e3,
    ("mV", "V"): 1e-3,
    ("V", "mV"): 1e3,
    ("mA", "A"): 1e-3,
    ("A", "mA"): 1e3,
    ("g", "kg"): 1e-3,
    ("kg", "g"): 1e3,
    ("mm", "m"): 1e-3,
    ("m", "mm"): 1e3,
    ("N.mm", "N.m"): 1e-3,
}


def unit_key(unit: str) -> str:
    """A unit's spelling normalised for comparison (``"N m"``, ``"N.m"``, ``"N*m"``, ``"Nm"``
    all give ``"N.m"``; ``"m/s^2"`` gives ``"m/s2"``)."""
    text = str(unit).strip()
    text = re.sub(r"[\s.*\u00b7]+", ".", text).replace("^", "")
    return ".".join(_COMPOUNDS.get(part, part) for part in text.split("."))


def conversion_factor(src: str, dst: str) -> float | None:
    """The factor k of ``value_in_dst = k * value_in_src`` (:data:`UNIT_CONVERSIONS`), or
    None when the checker knows no conversion between the two spellings."""
    return UNIT_CONVERSIONS.get((unit_key(src), unit_key(dst)))
