"""Typed FMU values as diagram signals: value references and a ctypes buffer per FMI type.

:class:`ValueGroup` holds, for the ports of one FMI type (``Real``, ``Integer``, ...,
``Float64``, ``Int8``, ... in FMI 3.0), the value references and one ctypes buffer, so that
one ``fmi2Get<T>`` / ``fmi3Get<T>`` call reads them, and converts to and from the float
signals of the diagram: integers exactly up to 2**53, out-of-range or non-integral values
refused by name. :class:`~.instance.FMUInstance` makes the groups and makes the calls.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

import numpy as np

from .description import FMUPort
from .errors import FMUError

__all__ = ["ValueGroup", "fmi_type"]

#: (fmpy function suffix, ctypes type) of each FMI 2.0 type.
_FMI2_TYPES: dict[str, tuple[str, Any]] = {
    "Real": ("Real", ctypes.c_double),
    "Integer": ("Integer", ctypes.c_int),
    "Enumeration": ("Integer", ctypes.c_int),
    "Boolean": ("Boolean", ctypes.c_int),
    "String": ("String", ctypes.c_char_p),
}
_FMI3_TYPES: dict[str, tuple[str, Any]] = {
    "Float64": ("Float64", ctypes.c_double),
    "Float32": ("Float32", ctypes.c_float),
    "Int8": ("Int8", ctypes.c_int8),
    "UInt8": ("UInt8", ctypes.c_uint8),
    "Int16": ("Int16", ctypes.c_int16),
    "UInt16": ("UInt16", ctypes.c_uint16),
    "Int32": ("Int32", ctypes.c_int32),
    "UInt32": ("UInt32", ctypes.c_uint32),
    "Int64": ("Int64", ctypes.c_int64),
    "UInt64": ("UInt64", ctypes.c_uint64),
    "Enumeration": ("Int64", ctypes.c_int64),
    "Boolean": ("Boolean", ctypes.c_bool),
    "String": ("String", ctypes.c_char_p),
}
_EXACT = 2**53  # integers up to this magnitude cross a float64 signal exactly


def fmi_type(fmi_major: int, name: str) -> tuple[str, Any]:
    """``(fmpy function suffix, ctypes type)`` of the FMI type ``name`` (``"Real"``,
    ``"Float64"``, ...) in FMI ``fmi_major`` (2 or 3)."""
    return (_FMI2_TYPES if fmi_major == 2 else _FMI3_TYPES)[name]


def _integer_range(ctype: Any) -> tuple[int, int]:
    bits = 8 * ctypes.sizeof(ctype)
    if ctype in (ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint64):
        return 0, 2**bits - 1
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


class ValueGroup:
    """The ports of one FMI type: value references, a ctypes buffer and per-port slices."""

    def __init__(self, fmi_type: str, ports: list[FMUPort], fmi_major: int) -> None:
        table = _FMI2_TYPES if fmi_major == 2 else _FMI3_TYPES
        suffix, self.ctype = table[fmi_type]
        self.type = fmi_type
        self.kind = ports[0].kind
        self.get_function = f"fmi{fmi_major}Get{suffix}"
        self.set_function = f"fmi{fmi_major}Set{suffix}"
        self.fmi_major = fmi_major
        vrs = [vr for p in ports for vr in p.value_references]
        self.n_vr = len(vrs)
        self.vrs = (ctypes.c_uint * self.n_vr)(*vrs)
        self.n_values = sum(p.width for p in ports)
        self.buffer: Any = (self.ctype * self.n_values)()  # a ctypes array of the FMI type
        self.view = np.ctypeslib.as_array(self.buffer)
        self.slices: list[tuple[FMUPort, int, int]] = []
        pos = 0
        for p in ports:
            self.slices.append((p, pos, pos + p.width))
            pos += p.width
        self.range = _integer_range(self.ctype) if self.kind == "integer" else None

    def args(self) -> tuple[Any, ...]:
        """The arguments after the instance of ``fmi<N>Get<T>`` / ``fmi<N>Set<T>``."""
        if self.fmi_major == 2:
            return (self.vrs, self.n_vr, self.buffer)
        return (self.vrs, self.n_vr, self.buffer, self.n_values)

    def to_signals(self, model: str) -> dict[str, np.ndarray]:
        """The buffer as float arrays by port; refuses integers a float64 cannot hold."""
        if self.ctype is ctypes.c_double:  # the common case, as fast as possible
            view = self.view
            return {p.name: view[lo:hi].copy() for p, lo, hi in self.slices}
        out = {}
        for p, lo, hi in self.slices:
            raw = self.view[lo:hi]
            if self.kind == "integer" and np.any(np.abs(raw.astype(object)) > _EXACT):
                raise FMUError(
                    f"FMU {model!r}: output {p.name!r} ({p.type}) = {raw.tolist()} is beyond "
                    f"2**53 in magnitude and cannot cross a float signal exactly"
                )
            out[p.name] = raw.astype(float)
        return out

    def from_signals(
        self, inputs: Mapping[str, np.ndarray], model: str, track: bool = False
    ) -> bool:
        """Write the inputs into the buffer (checked).

        With ``track``, return whether any value changed (Model Exchange needs to know);
        otherwise return True.
        """
        if self.kind == "real" and not track:  # the common case, as fast as possible
            view = self.view
            for p, lo, hi in self.slices:
                view[lo:hi] = inputs[p.name]
            return True
        changed = False
        for p, lo, hi in self.slices:
            value = np.asarray(inputs[p.name], dtype=float)
            if self.kind == "integer" and self.range is not None:
                lo_ok, hi_ok = self.range
                if not (
                    np.all(value == np.round(value)) and np.all((value >= lo_ok) & (value <= hi_ok))
                ):
                    raise FMUError(
                        f"FMU {model!r}: input {p.name!r} is an {p.type} port and got "
                        f"{value.tolist()}; it takes whole numbers in [{lo_ok}, {hi_ok}]"
                    )
                new = np.array([int(x) for x in value], dtype=self.view.dtype)
            elif self.kind == "boolean":
                if not np.all((value == 0.0) | (value == 1.0)):
                    raise FMUError(
                        f"FMU {model!r}: input {p.name!r} is a Boolean port and got "
                        f"{value.tolist()}; it takes 0 (false) or 1 (true)"
                    )
                new = value.astype(self.view.dtype)
            else:
                new = value.astype(self.view.dtype)
            if not np.array_equal(self.view[lo:hi], new):
                changed = True
                self.view[lo:hi] = new
        return changed
