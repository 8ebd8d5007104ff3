"""One tuning process per study: ``tune`` (and ``tune --resume``) holds a lock on the study.

Two processes writing trials into one Optuna study end with Optuna's
``UpdateFinishedTrialError`` in the first one. :func:`study_lock` holds
``OUT/<controller>/.tune.lock`` (:func:`nnpid_cosim.experiments.lockfile.held`) while a
study is tuned: a second process is refused with a :class:`StudyLockedError` naming the
process that holds it; a lock file left by a process that died is taken over (the lock
is the kernel's ``flock``, released with its process), and :attr:`LockInfo.stale
<nnpid_cosim.experiments.lockfile.LockInfo.stale>` says whose it was.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.experiments.lockfile import LockHeldError, LockInfo, held

__all__ = ["StudyLockedError", "study_lock"]


class StudyLockedError(NnpidCosimError, RuntimeError):
    """Another live process is tuning the study (the message names it)."""


@contextlib.contextmanager
def study_lock(out: str | Path, controller: str) -> Iterator[LockInfo]:
    """Hold the lock of the study ``out/<controller>/study.sqlite3`` while the block runs.

    Parameters
    ----------
    out : path-like
        The tuning output folder (``--out``).
    controller : str
        The controller whose study is tuned.

    Raises
    ------
    StudyLockedError
        Another live process holds the study: ``the study OUT/pid/study.sqlite3 is in use
        by process 1234 (nnpid-cosim tune ...) since ...``.
    """
    folder = Path(out) / controller
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with held(folder / ".tune.lock", f"the study {folder / 'study.sqlite3'}") as info:
            yield info
    except LockHeldError as exc:
        raise StudyLockedError(str(exc)) from None
