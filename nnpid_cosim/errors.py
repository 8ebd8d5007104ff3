"""The root of every error the project raises: :class:`NnpidCosimError`.

Each project error also subclasses the built-in exception that says what kind of error it
is (``ValueError`` for a refused input, ``RuntimeError`` for a failed run or build), so both
``except NnpidCosimError`` (everything this package refuses or fails with) and the usual
built-in clauses catch it. ``tests/test_errors.py`` checks that every exception class of the
package derives from it.
"""

from __future__ import annotations

__all__ = ["NnpidCosimError"]


class NnpidCosimError(Exception):
    """Base class of every error raised by nnpid-cosim."""
