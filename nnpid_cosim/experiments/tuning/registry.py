"""Registering tuned settings: ``nnpid_cosim/data/tuning.json``.

The file holds, per tuned controller, the record of its tuning run (budget, every trial,
best value, bounds and the bounds hit); :mod:`nnpid_cosim.controllers.settings` reads the
registered settings from it. It is written only by ``nnpid-cosim tune --register``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nnpid_cosim.analysis.atomic import atomic_write_text
from nnpid_cosim.constants import TUNING_JSON

__all__ = ["TUNING_JSON", "register", "registered"]

# The registered tuning record of the package: TUNING_JSON, owned by nnpid_cosim.constants.


def registered(path: str | Path = TUNING_JSON) -> dict[str, Any]:
    """The stored records ``{controller: record}`` (empty if the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return {}
    return dict(json.loads(path.read_text())["controllers"])


def register(records: Mapping[str, Mapping[str, Any]], path: str | Path = TUNING_JSON) -> Path:
    """Store ``records`` (``{controller: record}``), replacing those controllers' entries."""
    path = Path(path)
    controllers = registered(path)
    controllers.update({k: dict(v) for k, v in records.items()})
    budgets = sorted({int(r["budget"]) for r in controllers.values()})
    data = {
        "written_by": "nnpid-cosim tune --register",
        "budgets": budgets,
        "controllers": dict(sorted(controllers.items())),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")  # never a half-written record
    return path
