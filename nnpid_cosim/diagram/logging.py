"""Which internal signals a block can log: kept as the master's import path.

The code lives with the block contract, in :mod:`nnpid_cosim.blocks.log_signals`, so that a
block's own accelerated form can read its logged signals without importing the master.
"""

from __future__ import annotations

from nnpid_cosim.blocks.log_signals import DIAGNOSTIC_UNITS, log_interface

__all__ = ["DIAGNOSTIC_UNITS", "log_interface"]
