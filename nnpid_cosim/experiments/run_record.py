"""What ``reproduce`` writes into ``run.json`` about each run, scenario, controller and the
machine (the plain-data helpers of :mod:`nnpid_cosim.experiments.reproduction`)."""

from __future__ import annotations

import os
import platform
from importlib import metadata
from typing import Any

import numpy as np

__all__ = [
    "versions",
    "run_record",
    "event_times",
    "load_average",
    "variant_settings",
    "json_default",
    "scenario_info",
    "controller_settings",
]


def versions() -> dict[str, str]:
    """Package name -> installed version (Python, nnpid-cosim and its main dependencies)."""
    versions = {"python": platform.python_version()}
    for package in ("nnpid-cosim", "numpy", "scipy", "casadi", "control", "fmpy", "matplotlib"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def run_record(result: Any, variant_of: dict[str, str] | None = None) -> dict[str, Any]:
    """One run of a campaign as plain data (``variant_of``: run id -> the name it is shown as);
    its ``status`` is the :class:`~nnpid_cosim.run_status.RunStatus` value (``ok``,
    ``diverged``, ``failed``; before RunStatus, run.json had ``diverged`` and ``failed``
    flags: :meth:`~nnpid_cosim.run_status.RunStatus.from_record` reads both)."""
    return {
        "scenario": result.config.scenario,
        "controller": (variant_of or {}).get(result.config.run_id, result.config.controller),
        "seed": result.config.seed,
        "run_id": result.config.run_id,
        "wall_time_s": round(result.wall_time_s, 3),
        "status": str(result.status),
        "error": result.error,
    }


def event_times(scenarios: list[str]) -> dict[str, float]:
    """scenario -> the instant of its disturbance pulse or payload change (s)."""
    from nnpid_cosim.experiments.scenarios import get_scenario

    times = {}
    for name in scenarios:
        s = get_scenario(name)
        if s.disturbance is not None:
            times[name] = s.disturbance.start
        elif s.payload_change is not None:
            times[name] = s.payload_change.time
    return times


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages, or None where the system has none."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover - not available
        return None


def variant_settings(names: list[str]) -> dict[str, Any]:
    """The controller, options and description of each named variant."""
    from nnpid_cosim.experiments.ablations import VARIANTS

    return {n: {"controller": VARIANTS[n].controller, "options": VARIANTS[n].options,
                "description": VARIANTS[n].description} for n in names}  # fmt: skip


def json_default(value: Any) -> Any:
    """``json.dumps``'s fallback: numpy scalars and arrays as numbers and lists, else str."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def scenario_info(scenario: Any) -> dict[str, Any]:
    """A scenario's description, load (kg), disturbance, noise (deg) and poses (deg)."""
    return {
        "description": scenario.description,
        "payload_kg": scenario.payload,
        "disturbance": None if scenario.disturbance is None else vars(scenario.disturbance),
        "noise_sigma_deg": scenario.noise_sigma_deg,
        "q0_deg": np.degrees(scenario.q0).round(6).tolist(),
        "q_ref_deg": np.degrees(scenario.q_ref).round(6).tolist(),
    }


def controller_settings(controllers: list[str]) -> dict[str, Any]:
    """Each controller's stored settings (:func:`~nnpid_cosim.controllers.controller_settings`)."""
    from nnpid_cosim.controllers import controller_settings

    return {name: controller_settings(name) for name in controllers}
