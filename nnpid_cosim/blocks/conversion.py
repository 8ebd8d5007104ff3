"""``UnitConversion``: a Gain between two units that takes its factor from the unit checker."""

from __future__ import annotations

from .signal import Gain

__all__ = ["UnitConversion"]


class UnitConversion(Gain):
    """Convert a signal from one unit into another (Simulink's Unit Conversion block).

    Parameters
    ----------
    from_unit, to_unit : str
        The units of ``u`` and ``y``: a pair the unit checker knows
        (:data:`nnpid_cosim.diagram.units.UNIT_CONVERSIONS`: deg and rad, deg/s and rad/s,
        rpm and rad/s, ms and s, mV and V, mA and A, g and kg, mm and m, N mm and N m, each
        way).
    width : int, optional
        Port width; default: the width of the signal connected to ``u``.

    Ports
    -----
    in ``u`` [width] (from_unit); out ``y`` [width] (to_unit).

    States: none (direct feedthrough). Maths: ``y = c u`` with ``c`` the known factor
    (``pi/180`` from deg to rad). It is a :class:`~nnpid_cosim.blocks.Gain`, so it runs in
    accelerated mode and linearises exactly.

    Raises
    ------
    ValueError
        For a pair of units without a known factor (the message lists the known pairs).
    """

    def __init__(self, from_unit: str, to_unit: str, *, width: int | None = None) -> None:
        from .unit_table import UNIT_CONVERSIONS, conversion_factor

        for what, unit in (("from_unit", from_unit), ("to_unit", to_unit)):
            if not isinstance(unit, str) or not unit.strip():
                raise ValueError(
                    f"UnitConversion {what} must be a unit such as 'deg', got {unit!r}"
                )
        factor = conversion_factor(from_unit, to_unit)
        if factor is None:
            known = ", ".join(f"{a} -> {b}" for a, b in UNIT_CONVERSIONS)
            raise ValueError(
                f"UnitConversion: no known factor from {from_unit!r} to {to_unit!r}; known: "
                f"{known} (for another conversion use Gain(k, input_unit=..., output_unit=...))"
            )
        self.from_unit, self.to_unit = from_unit, to_unit
        super().__init__(factor, width=width, input_unit=from_unit, output_unit=to_unit)
