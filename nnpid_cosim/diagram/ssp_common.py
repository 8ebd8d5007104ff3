"""What SSP export (:mod:`nnpid_cosim.diagram.ssp`) and import
(:mod:`nnpid_cosim.diagram.ssp_import`) share: the error, the component type and
annotation, connector element names (``u[3]``)."""

from __future__ import annotations

from nnpid_cosim.element_names import group_elements as _group_elements
from nnpid_cosim.element_names import split_element
from nnpid_cosim.errors import NnpidCosimError

__all__ = [
    "ANNOTATION",
    "FMU_TYPE",
    "SSPError",
    "element_base",
    "element_index",
    "fmu_blocks",
    "group_elements",
]

FMU_TYPE = "application/x-fmu-sharedlibrary"
#: the type of this project's component annotation: FMUBlock settings SSP has no words for
ANNOTATION = "org.nnpid-cosim.fmublock"


class SSPError(NnpidCosimError, ValueError):
    """A diagram cannot be exported as SSP, or an SSP archive cannot be imported."""


def fmu_blocks() -> tuple[type, type]:
    """The block classes SSP exchanges: (FMUBlock, Constant)."""
    from ..blocks import Constant
    from ..blocks.fmu import FMUBlock

    return FMUBlock, Constant


def group_elements(names: list[str]) -> dict[str, list[str]]:
    """``["u[1]", "u[2]", "t"]`` -> ``{"u": ["u[1]", "u[2]"], "t": ["t"]}`` (element order)."""
    return _group_elements(names)


def element_base(name: str) -> str:
    """``"u[3]"`` -> ``"u"``; a name without an index is its own base."""
    return split_element(name)[0]


def element_index(name: str) -> int:
    """``"u[3]"`` -> 3; a name without an index is element 1."""
    index = split_element(name)[1]
    return 1 if index is None else index
