"""The root of every error the project raises: :class:`NnpidCosimError`.

Each project error also subclasses the built-in exception that says what kind of error it
is (``ValueError`` for a refused input, ``RuntimeError`` for a failed run or build), so both
``except NnpidCosimError`` (everything this package refuses or fails with) and the usual
built-in clauses catch it. ``tests/test_errors.py`` checks that every exception class of the
package derives from it.

:func:`check_choice` and :func:`check_range` build the refusal of a value that is not one
of the accepted ones, or outside its range, naming the value and what is accepted.

The command line shows the project's warnings (those that subclass it, such as
``NotAcceleratedWarning``) as one line each, ``nnpid-cosim: note: ...``, without the source
line Python's default format adds (:func:`show_warnings_as_notes`; the campaign's worker
processes install it too). Other warnings keep Python's format.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Iterable
from typing import Any

__all__ = ["NnpidCosimError", "check_choice", "check_range", "show_warnings_as_notes"]


class NnpidCosimError(Exception):
    """Base class of every error raised by nnpid-cosim."""


def check_choice(
    name: str, value: Any, accepted: Iterable[Any], *, error: type[Exception] = ValueError
) -> Any:
    """Return ``value`` if it is one of ``accepted``, else raise ``error`` naming both:
    ``unknown plant 'lego'; accepted: analytical, fmu``.

    Parameters
    ----------
    name : str
        What the value is (``"plant"``), as the message names it.
    value : object
        The value given.
    accepted : iterable
        The accepted values, in the order the message lists them.
    error : exception class
        Raised on a refusal (default ``ValueError``; a command's ``UsageError``).
    """
    choices = list(accepted)
    if value not in choices:
        listed = ", ".join(str(c) for c in choices) or "none"
        raise error(f"unknown {name} {value!r}; accepted: {listed}")
    return value


def check_range(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    error: type[Exception] = ValueError,
) -> Any:
    """Return ``value`` if ``low <= value <= high`` (either bound may be None: unbounded),
    else raise ``error``: ``--seeds must be >= 1, got 0``, ``x must be in [0, 1], got 2``.

    A NaN is outside every range; the bounds and the value carry the caller's units (say
    them in ``name``, ``"t_end (s)"``).
    """
    inside = (low is None or value >= low) and (high is None or value <= high)
    if not inside or value != value:  # NaN compares False with everything
        if low is not None and high is not None:
            wanted = f"in [{low:g}, {high:g}]"
        elif low is not None:
            wanted = f">= {low:g}"
        elif high is not None:
            wanted = f"<= {high:g}"
        else:
            wanted = "a number"
        raise error(f"{name} must be {wanted}, got {value}")
    return value


def show_warnings_as_notes() -> None:
    """Print the project's warnings as ``nnpid-cosim: note: <message>`` on stderr.

    Installed by the command line and by the campaign's worker processes. A warning whose
    category does not subclass :class:`NnpidCosimError` goes to the previous handler.
    """
    previous = warnings.showwarning
    if getattr(previous, "_nnpid_cosim_notes", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        if isinstance(category, type) and issubclass(category, NnpidCosimError):
            print(f"nnpid-cosim: note: {message}", file=sys.stderr if file is None else file)
            return
        previous(message, category, filename, lineno, file, line)

    show._nnpid_cosim_notes = True  # type: ignore[attr-defined]
    warnings.showwarning = show
