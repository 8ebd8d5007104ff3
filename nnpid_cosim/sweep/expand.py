"""The runs of a spec: :class:`RunConfig` (one run and its ``run_id``) and :func:`expand`
(controllers x scenarios x grid x random draws x seeds, identical runs once).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .spec import _STEP, VARIABLES, SweepSpec, _freeze, _jsonable, _owner

__all__ = [
    "RunConfig",
    "expand",
]


@dataclass(frozen=True)
class RunConfig:
    """One run of a sweep: everything that determines its result.

    Attributes
    ----------
    controller, scenario : str
        Registry names.
    seed : int
        Seed of the controller's initial weights and of the measurement noise.
    plant : str
        ``"analytical"`` or ``"fmu"``.
    t_end : float
        Duration (s).
    payload : float
        Tip mass (kg).
    disturbance_amplitude, disturbance_start, disturbance_duration : float or None
        The torque pulse (N m, s, s); None when the run has none.
    noise_sigma_deg : float
        Measurement noise (deg).
    controller_options : tuple of (name, value)
        Settings that replace the registered controller's (sorted by name).
    controller_settings : tuple of (name, value)
        The controller's effective settings (stored ones updated by the options), in the
        identity so that retuned stored settings make new runs.
    q0, q_ref : tuple of float
        Initial and reference pose (rad), the scenario's.
    fmu_path : str or None
        The FMU for ``plant="fmu"`` (not in the identity; its content hash is).
    fmu_sha256 : str or None
        SHA-256 of the FMU file.
    sample : int
        Index of the random draw (-1 without ``[random]``); not in the identity.
    """

    controller: str
    scenario: str
    seed: int
    plant: str = "analytical"
    t_end: float = 5.0
    payload: float = 0.0
    disturbance_amplitude: float | None = None
    disturbance_start: float | None = None
    disturbance_duration: float | None = None
    noise_sigma_deg: float = 0.0
    controller_options: tuple[tuple[str, Any], ...] = ()
    controller_settings: tuple[tuple[str, Any], ...] = ()
    q0: tuple[float, ...] = ()
    q_ref: tuple[float, ...] = ()
    fmu_path: str | None = None
    fmu_sha256: str | None = None
    sample: int = -1

    def identity(self) -> dict[str, Any]:
        """The configuration that determines the result (JSON-able)."""
        disturbance = None
        if self.disturbance_amplitude is not None:
            disturbance = {
                "amplitude_N_m": self.disturbance_amplitude,
                "start_s": self.disturbance_start,
                "duration_s": self.disturbance_duration,
            }
        return _jsonable(
            {
                "controller": self.controller,
                "controller_settings": dict(self.controller_settings),
                "scenario": self.scenario,
                "payload_kg": self.payload,
                "disturbance": disturbance,
                "noise_sigma_deg": self.noise_sigma_deg,
                "q0_rad": self.q0,
                "q_ref_rad": self.q_ref,
                "plant": self.plant,
                "fmu_sha256": self.fmu_sha256,
                "t_end_s": self.t_end,
                "step_s": _STEP,
                "seed": self.seed,
            }
        )

    def config_json(self) -> str:
        """The identity as canonical JSON (sorted keys, no spaces)."""
        return json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))

    @property
    def run_id(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`config_json`."""
        return hashlib.sha256(self.config_json().encode()).hexdigest()[:16]

    def scenario_object(self) -> Any:
        """The :class:`~nnpid_cosim.scenarios.Scenario` of this run."""
        from ..scenarios import TorqueDisturbance, with_overrides

        disturbance = None
        if self.disturbance_amplitude is not None:
            disturbance = TorqueDisturbance(
                float(self.disturbance_amplitude),
                float(self.disturbance_start),
                float(self.disturbance_duration),
            )
        return with_overrides(
            self.scenario,
            payload=self.payload,
            disturbance=disturbance,
            noise_sigma_deg=self.noise_sigma_deg,
        )

    def label(self) -> str:
        return f"{self.scenario}/{self.controller} seed {self.seed} [{self.run_id[:8]}]"


def _random_draws(spec: SweepSpec) -> list[dict[str, Any]]:
    """``spec.samples`` dicts variable -> value; each variable has its own seeded stream."""
    draws: list[dict[str, Any]] = [{} for _ in range(spec.samples)]
    for var, (dist, params) in spec.random.items():
        rng = np.random.default_rng([spec.random_seed, zlib.crc32(var.encode())])
        if dist == "choice":
            picks = rng.integers(0, len(params), size=spec.samples)
            values = [params[int(i)] for i in picks]
        else:
            u = rng.random(spec.samples)
            low, high = params
            if dist == "uniform":
                values = [low + float(x) * (high - low) for x in u]
            else:
                a, b = math.log(low), math.log(high)
                values = [min(max(math.exp(a + float(x) * (b - a)), low), high) for x in u]
        for i, v in enumerate(values):
            draws[i][var] = v
    return draws


def _file_sha256(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def expand(spec: SweepSpec) -> list[RunConfig]:
    """Every run of a spec, in order; identical configurations appear once.

    Nesting: controllers, scenarios, grid combinations (condition variables, then the
    controller's settings, each in spec order), random draws, seeds.
    """
    from ..controllers import controller_settings
    from ..scenarios import TorqueDisturbance, get_scenario

    fmu_path, fmu_sha = spec.fmu_path, None
    if spec.plant == "fmu":
        if fmu_path is None:
            from ..fmus import ensure_fmu

            fmu_path = str(Path(ensure_fmu()).resolve())
        fmu_sha = _file_sha256(fmu_path)
    draws = _random_draws(spec)
    sampled = bool(spec.random)
    out: list[RunConfig] = []
    seen: set[str] = set()
    for ctrl in spec.controllers:
        stored = controller_settings(ctrl)
        axes = [(k, v) for k, v in spec.grid.items() if _owner(k) in (None, ctrl)]
        for scen_name in spec.scenarios:
            base = get_scenario(scen_name)
            for combo in itertools.product(*(v for _, v in axes)):
                for index, draw in enumerate(draws):
                    values: dict[str, Any] = {
                        **spec.fixed,
                        **dict(zip([k for k, _ in axes], combo, strict=True)),
                        **draw,
                    }
                    cond = {
                        "payload": base.payload,
                        "noise_sigma_deg": base.noise_sigma_deg,
                    }
                    dist = base.disturbance
                    if any(k.startswith("disturbance_") for k in values):
                        dist = dist or TorqueDisturbance()
                    for var in VARIABLES:
                        if var in values:
                            cond[var] = float(values[var])
                    if dist is not None:
                        amp = cond.get("disturbance_amplitude", dist.amplitude)
                        start = cond.get("disturbance_start", dist.start)
                        duration = cond.get("disturbance_duration", dist.duration)
                    else:
                        amp = start = duration = None
                    options = {
                        k.split(".", 1)[1]: v for k, v in values.items() if _owner(k) == ctrl
                    }
                    settings = {**stored, **options}
                    for seed in spec.seeds:
                        config = RunConfig(
                            controller=ctrl,
                            scenario=scen_name,
                            seed=int(seed),
                            plant=spec.plant,
                            t_end=spec.t_end,
                            payload=float(cond["payload"]),
                            disturbance_amplitude=None if amp is None else float(amp),
                            disturbance_start=None if start is None else float(start),
                            disturbance_duration=None if duration is None else float(duration),
                            noise_sigma_deg=float(cond["noise_sigma_deg"]),
                            controller_options=tuple(sorted(options.items())),
                            controller_settings=tuple(
                                sorted((k, _freeze(v)) for k, v in settings.items())
                            ),
                            q0=tuple(base.q0),
                            q_ref=tuple(base.q_ref),
                            fmu_path=fmu_path,
                            fmu_sha256=fmu_sha,
                            sample=index if sampled else -1,
                        )
                        run_id = config.run_id
                        if run_id not in seen:
                            seen.add(run_id)
                            out.append(config)
    return out
