"""The one status of a run: :class:`RunStatus` (``ok``, ``diverged``, ``failed``).

Every result type, record and file of a run spells its outcome with it: the master's
:class:`~nnpid_cosim.diagram.result.SimulationResult` (``status``), a scenario's
:class:`~nnpid_cosim.experiments.scenarios.ScenarioRun`, a campaign's
:class:`~nnpid_cosim.experiments.sweep.worker.RunResult`, the store's ``status`` column and
the ``status`` of each run in ``run.json`` and of a result's JSON sidecar.
:meth:`RunStatus.from_record` also reads the records written before it (a sidecar's
``"complete": true``, a run record's ``"diverged"`` and ``"failed"`` flags).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

from nnpid_cosim.errors import accepted_text

__all__ = ["RunStatus"]


class RunStatus(str, enum.Enum):
    """How a run ended.

    A ``str`` enum: ``RunStatus.OK == "ok"``, ``str(RunStatus.OK) == "ok"``,
    ``f"{RunStatus.OK}"`` is ``ok`` and ``{"ok": 1}[RunStatus.OK] == 1``, so it is written to
    CSV, JSON and Parquet as its value and counts with the strings read back.

    - ``OK``: the run reached its end time.
    - ``DIVERGED``: it stopped early because the loop blew up numerically (a non-finite
      signal reached a block, or a controller's weights diverged); its samples up to then
      are kept.
    - ``FAILED``: it stopped early for any other reason (a block raised, an FMU returned an
      error); its samples up to then are kept.
    """

    OK = "ok"
    DIVERGED = "diverged"
    FAILED = "failed"

    # the value's str, format and hash: a status and its value are one dict key
    __str__ = str.__str__
    __format__ = str.__format__  # type: ignore[assignment]
    __hash__ = str.__hash__

    @property
    def stopped_early(self) -> bool:
        """True for ``diverged`` and ``failed``: the run did not reach its end time."""
        return self is not RunStatus.OK

    @classmethod
    def of(cls, *, diverged: bool = False, failed: bool = False) -> RunStatus:
        """The status of a run from the two flags older results carried (``failed`` wins)."""
        return cls.FAILED if failed else cls.DIVERGED if diverged else cls.OK

    @classmethod
    def read(cls, value: object) -> RunStatus:
        """The status spelled by ``value``: a RunStatus or one of ``ok``, ``diverged``,
        ``failed``.

        Raises
        ------
        ValueError
            Naming the value and the accepted spellings.
        """
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            for member in cls:
                if value == member.value:
                    return member
        raise ValueError(f"not a run status: {value!r}; " + accepted_text(m.value for m in cls))

    @classmethod
    def from_record(cls, record: Mapping[str, object]) -> RunStatus:
        """The status of a run's record (a JSON sidecar, a ``run.json`` entry, a store row),
        in today's spelling or an older one.

        ``{"status": "ok"}`` (today); ``{"complete": bool}`` (result sidecars before
        RunStatus: True is ``ok``, False ``failed``); ``{"diverged": bool, "failed": bool}``
        (run records before RunStatus; :meth:`of`). A record with none of them is ``ok``.

        Raises
        ------
        ValueError
            When ``status`` is not a run status (:meth:`read`).
        """
        if "status" in record:
            return cls.read(record["status"])
        if "complete" in record:
            return cls.OK if record["complete"] else cls.FAILED
        return cls.of(diverged=bool(record.get("diverged")), failed=bool(record.get("failed")))
