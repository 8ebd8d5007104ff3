"""The root of every error the project raises: :class:`NnpidCosimError`.

Each project error also subclasses the built-in exception that says what kind of error it
is (``ValueError`` for a refused input, ``RuntimeError`` for a failed run or build), so both
``except NnpidCosimError`` (everything this package refuses or fails with) and the usual
built-in clauses catch it. ``tests/test_errors.py`` checks that every exception class of the
package derives from it.

:func:`check_choice` and :func:`check_range` build the refusal of a value that is not one
of the accepted ones, or outside its range, naming the value and what is accepted;
:func:`choice_message` and :func:`accepted_text` give the same words to a caller that raises
its own error (a file error with its line) or builds a longer message. No other module writes
``accepted:`` itself (``tests/test_checks.py`` scans for it). :func:`check_run_mode` is the one
check of a run mode.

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

from .constants import RUN_MODES

__all__ = [
    "NnpidCosimError",
    "accepted_text",
    "check_choice",
    "check_range",
    "check_run_mode",
    "choice_message",
    "range_message",
    "show_warnings_as_notes",
]


class NnpidCosimError(Exception):
    """Base class of every error raised by nnpid-cosim."""


def accepted_text(
    accepted: Iterable[Any],
    *,
    quote: bool = False,
    empty: str = "none",
    what: str = "",
    sep: str = ", ",
) -> str:
    """The tail of every refusal that lists what is accepted: ``accepted: analytical, fmu``.

    Parameters
    ----------
    accepted : iterable
        The accepted values, in the order the message lists them.
    quote : bool
        List each value as its ``repr`` (``'pid', 'nnpid'``) instead of its ``str``.
    empty : str
        What the message says when nothing is accepted (``"none"``).
    what : str
        Written before the list (``"the input ports no connection drives: "``).
    sep : str
        Between the values (``", "``).
    """
    listed = sep.join(repr(c) if quote else str(c) for c in accepted)
    return f"accepted: {what}{listed or empty}"


def choice_message(
    name: str,
    value: Any,
    accepted: Iterable[Any],
    *,
    where: str = "",
    quote: bool = False,
    empty: str = "none",
) -> str:
    """The refusal of a value that is not one of ``accepted``:
    ``unknown key 'x' in [fmu]; accepted: inputs, outputs``.

    For a caller that raises its own error class with more arguments than the message (a
    file error with its line), or collects messages; :func:`check_choice` raises it.

    Parameters
    ----------
    name : str
        What the value is (``"plant"``, ``"key"``).
    value : object
        The value given (shown as its ``repr``).
    accepted : iterable
        The accepted values (see :func:`accepted_text` for ``quote`` and ``empty``).
    where : str
        Where the value was given, after it (``" in [fmu]"``; empty by default).
    """
    tail = accepted_text(accepted, quote=quote, empty=empty)
    return f"unknown {name} {value!r}{where}; {tail}"


def _is_one_of(value: Any, choices: list[Any]) -> bool:
    """``value in choices``, False for a value that cannot be compared (an array)."""
    try:
        return any(value is c or bool(value == c) for c in choices)
    except (TypeError, ValueError):
        return False


def check_choice(
    name: str,
    value: Any,
    accepted: Iterable[Any],
    *,
    error: type[Exception] = ValueError,
    where: str = "",
    quote: bool = False,
) -> Any:
    """Return ``value`` if it is one of ``accepted``, else raise ``error`` naming both:
    ``unknown plant 'lego'; accepted: analytical, fmu`` (:func:`choice_message`).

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
    where, quote
        As for :func:`choice_message`.
    """
    choices = list(accepted)
    if not _is_one_of(value, choices):
        raise error(choice_message(name, value, choices, where=where, quote=quote))
    return value


def check_run_mode(mode: Any, *, error: type[Exception] = ValueError) -> str:
    """Return ``mode`` if it is one of :data:`~nnpid_cosim.constants.RUN_MODES`, else raise
    ``error``: ``unknown run mode 'fast'; accepted: auto, normal, accelerated``.

    The one check of a run mode: ``Diagram.run``, ``Diagram.run_batch``, ``run_scenario``,
    diagram files, saved diagrams, sweep specs and the studio's runs all call it.
    """
    if not isinstance(mode, str):
        raise error(choice_message("run mode", mode, RUN_MODES))
    return check_choice("run mode", mode, RUN_MODES, error=error)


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


def range_message(
    what: str, value: Any, interval: str, unit: str = "", *, at: str = "", detail: str = ""
) -> str:
    """The refusal of a value outside an interval written as text:
    ``ArmParameters.payload = 60.0 kg is out of range; accepted: [0, 50] kg (point mass ...)``.

    For ranges whose text carries more than :func:`check_range` writes (open or closed
    bounds, the unit after the value and after the interval).

    Parameters
    ----------
    what : str
        What the value is (``"PayloadChange payload"``).
    value : object
        The value given (shown as its ``repr``).
    interval : str
        The accepted interval as text (``"[0, 50]"``, ``"(0, inf)"``).
    unit : str
        The unit of the value and of the interval (``"kg"``; empty: none).
    at : str
        When or where the value was read, after the value (``" at t = 0.01 s"``).
    detail : str
        Appended after the interval (``" (the model description's min/max)"``).
    """
    u = f" {unit}" if unit else ""
    return f"{what} = {value!r}{u}{at} is out of range; accepted: {interval}{u}{detail}"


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
