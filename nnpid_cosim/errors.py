"""The root of every error the project raises: :class:`NnpidCosimError`.

Each project error also subclasses the built-in exception that says what kind of error it
is (``ValueError`` for a refused input, ``RuntimeError`` for a failed run or build), so both
``except NnpidCosimError`` (everything this package refuses or fails with) and the usual
built-in clauses catch it. ``tests/test_errors.py`` checks that every exception class of the
package derives from it.

The command line shows the project's warnings (those that subclass it, such as
``NotAcceleratedWarning``) as one line each, ``nnpid-cosim: note: ...``, without the source
line Python's default format adds (:func:`show_warnings_as_notes`; the campaign's worker
processes install it too). Other warnings keep Python's format.
"""

from __future__ import annotations

import sys
import warnings

__all__ = ["NnpidCosimError", "show_warnings_as_notes"]


class NnpidCosimError(Exception):
    """Base class of every error raised by nnpid-cosim."""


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
