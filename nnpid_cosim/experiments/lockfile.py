"""An exclusive lock on a folder's lock file that names its holder and outlives no process.

:func:`held` takes an ``flock`` on a lock file and writes the holder into it (process id,
host, command, start time). A second process is refused with a :class:`LockHeldError`
naming the holder. The kernel releases an ``flock`` when its process dies, so a lock file
left by a dead (killed) process holds no lock: the next process takes it over and is told
whose it was (:attr:`LockInfo.stale`). Within one process the lock is re-entrant: a
command that holds its folder (``reproduce`` through its outputs) can call code that takes
the same lock (the campaign's runs).

On systems without ``fcntl`` (not POSIX) the lock is not taken.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["LockHeldError", "LockInfo", "held"]


class LockHeldError(NnpidCosimError, RuntimeError):
    """The lock is held by another process (named in the message and :attr:`holder`)."""

    def __init__(self, message: str, holder: dict) -> None:
        super().__init__(message)
        self.holder = holder


@dataclasses.dataclass
class LockInfo:
    """What :func:`held` found: ``stale`` is the record of a dead holder it took over."""

    path: Path
    stale: dict | None = None


#: lock files this process holds: resolved path -> depth (the re-entrant count)
_HELD: dict[Path, int] = {}


def _holder_text(holder: dict) -> str:
    pid = holder.get("pid", "?")
    command = holder.get("command") or "?"
    since = holder.get("since")
    when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(since)) if since else ""
    host = holder.get("host")
    where = f" on {host}" if host and host != socket.gethostname() else ""
    return f"process {pid}{where} ({command}){when}"


def _read(handle) -> dict:
    handle.seek(0)
    try:
        data = json.loads(handle.read() or "{}")
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


@contextlib.contextmanager
def held(path: str | os.PathLike[str], what: str) -> Iterator[LockInfo]:
    """Hold the lock file ``path`` while the block runs.

    Parameters
    ----------
    path : path-like
        The lock file (created; its folder must exist).
    what : str
        What the lock protects, for the message (``"the study out/pid"``).

    Raises
    ------
    LockHeldError
        Another live process holds it: ``"{what} is in use by process 1234 (nnpid-cosim
        tune ...) since ...; wait for it to finish, or stop it"``.
    """
    key = Path(path).resolve()
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield LockInfo(key)
        finally:
            _HELD[key] -= 1
        return
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield LockInfo(key)
        return
    handle = open(key, "a+")  # noqa: SIM115 - held for the block
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read(handle)
            raise LockHeldError(
                f"{what} is in use by {_holder_text(holder)}; wait for it to finish, or stop "
                f"it (lock file {key})",
                holder,
            ) from None
        previous = _read(handle)
        stale = previous if previous.get("pid") not in (None, os.getpid()) else None
        command = " ".join(["nnpid-cosim", *sys.argv[1:]])[:200]
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
                "since": time.time()}  # fmt: skip
        handle.seek(0)
        handle.truncate()
        handle.write(json.dumps(mine))
        handle.flush()
        _HELD[key] = 1
        try:
            yield LockInfo(key, stale)
        finally:
            del _HELD[key]
            handle.seek(0)
            handle.truncate()
            handle.flush()
    finally:
        handle.close()
