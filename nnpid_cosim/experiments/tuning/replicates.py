"""Tuning replicates per setting: the ``settings`` schema of ``nnpid_cosim/data/tuning.json``.

``nnpid-cosim tune --controller all --setting both --replicates 3 --register`` writes::

    {"schema": 2, "written_by": ..., "wall_time_s": ..., "budgets": [N],
     "runs": [{"controllers": [...], "budgets": [N], "wall_time_s": ...}, ...],
     "settings": {"paper" | "projected": {controller: [replicate, ...]}},
     "controllers": {controller: record}}

A run of a few controllers registered with ``merge`` (``tune --register`` of a subset, e.g.
an ablation tuned after the main run) replaces their entries and keeps the others; ``runs``
lists each run and its wall time, and ``wall_time_s`` is their sum.

Each replicate (:func:`replicate_entry`) holds ``sampler_seed``, ``trials`` (every completed
trial: number, value, params), ``n_trials``, ``best_value``, ``best_params``, ``settings`` (the
class keyword arguments: the setting's fixed ones and the best parameters), ``space`` (each
searched real setting's final ``[low, high]``), ``bounds_hit`` (the widenings) and
``wall_time_s``. ``controllers`` keeps the registered default that
:mod:`nnpid_cosim.controllers.settings` reads: per controller the full record of its
``projected`` replicate with the lowest best value (chosen on the tuning objective, never on
the evaluation seeds).

A record written before the settings existed (only ``controllers``) is read by
:func:`load_replicates` as the ``projected`` setting with one replicate, 0, marked
``legacy``: its settings are the registered ones, its sampler seed the one it was tuned with.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nnpid_cosim.errors import choice_message
from nnpid_cosim.experiments.tuning.registry import TUNING_JSON
from nnpid_cosim.experiments.tuning.spaces import SETTINGS

__all__ = [
    "SCHEMA",
    "Replicate",
    "replicate_entry",
    "load_replicates",
    "registered_default",
    "register_settings",
]

#: Version of the file layout with settings and replicates.
SCHEMA: int = 2


@dataclass(frozen=True)
class Replicate:
    """One tuning replicate of one controller in one setting.

    Attributes
    ----------
    setting : str
        ``"paper"`` or ``"projected"``.
    controller : str
        Registry (or ablation) name.
    replicate : int
        0, 1, 2, ... (the index in the file).
    sampler_seed : int
        Seed of the TPE sampler.
    settings : dict
        Class keyword arguments of the best trial (fixed and searched).
    best_value : float
        Best objective value F (dimensionless).
    n_trials : int
        Completed trials.
    space : dict
        name -> [low, high] searched at the end (units of each setting).
    bounds_hit : list
        The widenings.
    legacy : bool
        Read from a record without settings (the ``projected`` setting, replicate 0).
    """

    setting: str
    controller: str
    replicate: int
    sampler_seed: int
    settings: dict[str, Any]
    best_value: float
    n_trials: int
    space: dict[str, list[float]] = field(default_factory=dict)
    bounds_hit: list[dict[str, Any]] = field(default_factory=list)
    legacy: bool = False


def replicate_entry(record: Mapping[str, Any]) -> dict[str, Any]:
    """The replicate entry of one tuning record (:func:`~nnpid_cosim.experiments.tuning.tune`)."""
    return {
        "sampler_seed": int(record["config"]["sampler_seed"]),
        "n_trials": int(record["n_trials"]),
        "trials": [
            {"number": t["number"], "value": t["value"], "params": t["params"]}
            for t in record["trials"]
        ],  # fmt: skip
        "best_value": float(record["best_value"]),
        "best_params": dict(record["best_params"]),
        "settings": dict(record["settings"]),
        "space": {k: list(v) for k, v in record["bounds_final"].items()},
        "bounds_hit": list(record["bounds_hit"]),
        "wall_time_s": record.get("wall_time_s"),
    }


def load_replicates(
    path: str | Path = TUNING_JSON,
) -> dict[str, dict[str, list[Replicate]]]:
    """setting -> controller -> replicates, from either layout of the tuning record.

    Raises
    ------
    ValueError
        A ``settings`` entry naming an unknown setting, or a replicate without its keys.
    """
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or not ({"settings", "controllers"} & set(data)):
        raise ValueError(
            f"{path} has neither 'settings' nor 'controllers': not a tuning record of "
            "nnpid-cosim tune"
        )
    if "settings" not in data:  # the record before settings: projected, replicate 0
        legacy = {
            name: [Replicate("projected", name, 0, int(r["config"]["sampler_seed"]),
                             dict(r["settings"]), float(r["best_value"]), int(r["n_trials"]),
                             {k: list(v) for k, v in r.get("bounds_final", {}).items()},
                             list(r.get("bounds_hit", [])), legacy=True)]
            for name, r in data["controllers"].items()
        }  # fmt: skip
        return {"projected": legacy}
    out: dict[str, dict[str, list[Replicate]]] = {}
    for setting, by_controller in data["settings"].items():
        if setting not in SETTINGS:
            raise ValueError(f"{path}: " + choice_message("setting", setting, SETTINGS))
        out[setting] = {}
        for name, entries in by_controller.items():
            reps = []
            for k, e in enumerate(entries):
                missing = [
                    key for key in ("sampler_seed", "settings", "best_value") if key not in e
                ]
                if missing:
                    raise ValueError(f"{path}: {setting}/{name} replicate {k} lacks {missing}")
                rep = Replicate(
                    setting, name, k, int(e["sampler_seed"]), dict(e["settings"]),
                    float(e["best_value"]), int(e.get("n_trials", 0)),
                    dict(e.get("space", {})), list(e.get("bounds_hit", [])),
                )  # fmt: skip
                reps.append(rep)
            out[setting][name] = reps
    return out


def registered_default(
    settings: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]], controller: str
) -> int:
    """Index of the ``projected`` replicate of ``controller`` with the lowest best value."""
    entries = settings["projected"][controller]
    values = [float(e["best_value"]) for e in entries]
    return min(
        range(len(values)), key=lambda i: (values[i] if math.isfinite(values[i]) else math.inf, i)
    )


def register_settings(
    records: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
    *,
    wall_time_s: float,
    path: str | Path = TUNING_JSON,
    merge: bool = False,
) -> Path:
    """Write the tuning record of a run over settings and replicates (module docstring).

    Parameters
    ----------
    records : mapping
        setting -> controller -> the tuning records of its replicates, in sampler-seed order
        (:func:`~nnpid_cosim.experiments.tuning.tune`'s return values); every setting of
        :data:`~nnpid_cosim.experiments.tuning.spaces.SETTINGS` must be there with the same
        controllers.
    wall_time_s : float
        Wall time of the whole tuning run (s).
    path : path-like
        The file (default the package's ``data/tuning.json``), replaced as a whole.
    merge : bool
        Keep the entries of the controllers this run did not tune from the record at
        ``path`` (a run of one more controller, e.g. an ablation, added to the main run);
        the tuned controllers' entries are replaced. Without it the file holds this run only.
        ``runs`` lists every run that wrote the record (its controllers, budgets and wall
        time, s); ``wall_time_s`` is their sum.
    """
    if set(records) != set(SETTINGS):
        raise ValueError(
            f"register_settings needs every setting ({', '.join(SETTINGS)}), got {sorted(records)}"
        )
    names = {s: sorted(by) for s, by in records.items()}
    if len({tuple(v) for v in names.values()}) != 1:
        raise ValueError(f"every setting needs the same controllers, got {names}")
    settings = {s: {n: [replicate_entry(r) for r in reps] for n, reps in by.items()}
                for s, by in records.items()}  # fmt: skip
    budgets = sorted({int(r["budget"]) for by in records.values() for reps in by.values()
                      for r in reps})  # fmt: skip
    default = {n: dict(records["projected"][n][registered_default(settings, n)])
               for n in records["projected"]}  # fmt: skip
    path = Path(path)
    run: dict[str, Any] = {"controllers": names["projected"], "budgets": budgets,
           "wall_time_s": round(float(wall_time_s), 1)}  # fmt: skip
    runs = [run]
    if merge and path.exists():
        old = json.loads(path.read_text())
        if "settings" not in old:
            raise ValueError(f"{path} has no settings to merge into: register a full run first")
        for s in SETTINGS:
            settings[s] = {**{n: e for n, e in old["settings"].get(s, {}).items()
                              if n not in settings[s]}, **settings[s]}  # fmt: skip
        default = {**{n: r for n, r in old["controllers"].items() if n not in default},
                   **default}  # fmt: skip
        previous = old.get("runs") or [{"controllers": sorted(old["settings"]["projected"]),
                                        "budgets": old.get("budgets", []),
                                        "wall_time_s": old.get("wall_time_s")}]  # fmt: skip
        runs = [*previous, run]
        budgets = sorted({*old.get("budgets", []), *budgets})
    data = {
        "schema": SCHEMA,
        "written_by": "nnpid-cosim tune --controller all --setting both --register",
        "budgets": budgets,
        "wall_time_s": round(sum(float(r["wall_time_s"] or 0.0) for r in runs), 1),
        "runs": runs,
        "settings": {s: dict(sorted(by.items())) for s, by in settings.items()},
        "controllers": dict(sorted(default.items())),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)
    return path
