"""Blocks of the co-simulation diagram: the contract and the library."""

from .base import Block, BlockError, Port

__all__ = ["Block", "BlockError", "Port"]
