"""The one run description: :class:`RunConfig` (one run and its ``run_id``),
:func:`make_config` (a run of a named scenario and controller, as ``reproduce`` builds
them) and :func:`expand` (a sweep spec's controllers x scenarios x grid x random draws x
seeds, identical runs once).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.constants import DURATION, STEP
from nnpid_cosim.errors import check_choice
from nnpid_cosim.experiments.sweep.variables import VARIABLES, SweepSpec, _freeze, _jsonable, _owner

__all__ = [
    "MAX_RUNS",
    "RunConfig",
    "campaign_size",
    "check_campaign_size",
    "expand",
    "iter_configs",
    "make_config",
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
    faults : tuple of (name, fault)
        Fault fields of the :class:`~nnpid_cosim.experiments.scenarios.Scenario` to set
        (``sensor_dropout``, ``stuck_actuator``, ``payload_change``), sorted by name; in the
        identity when given.
    mode : str
        How the run is run (``"normal"`` or ``"accelerated"``, see
        :func:`~nnpid_cosim.experiments.scenarios.run_scenario`). Not in the identity: both modes
        give
        the same result bit for bit on the analytical arm's loops (the same generated C of
        the arm's step and the controllers' laws, at the same sample times;
        ``tests/test_sweep_modes.py``), so a run done in one mode is not run again in the
        other. It is stored with the run (the store's ``mode`` column), and resuming runs of
        one mode in the other says so.
    """

    controller: str
    scenario: str
    seed: int
    plant: str = "analytical"
    t_end: float = DURATION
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
    faults: tuple[tuple[str, Any], ...] = ()
    mode: str = "auto"

    def identity(self) -> dict[str, Any]:
        """The configuration that determines the result (JSON-able)."""
        disturbance = None
        if self.disturbance_amplitude is not None:
            disturbance = {
                "amplitude_N_m": self.disturbance_amplitude,
                "start_s": self.disturbance_start,
                "duration_s": self.disturbance_duration,
            }
        faults = {"faults": dict(self.faults)} if self.faults else {}
        return _jsonable(
            {
                **faults,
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
                "step_s": STEP,
                "seed": self.seed,
            }
        )

    def config_json(self) -> str:
        """The identity as canonical JSON (sorted keys, no spaces)."""
        return json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))

    @functools.cached_property
    def run_id(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`config_json` (computed once: the
        configuration is frozen)."""
        return hashlib.sha256(self.config_json().encode()).hexdigest()[:16]

    def scenario_object(self) -> Any:
        """The :class:`~nnpid_cosim.experiments.scenarios.Scenario` of this run."""
        from nnpid_cosim.experiments.scenarios import TorqueDisturbance, with_overrides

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
            **dict(self.faults),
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


def make_config(
    scenario: str,
    controller: str,
    seed: int,
    *,
    plant: str = "analytical",
    t_end: float = DURATION,
    fmu_path: str | os.PathLike | None = None,
    fmu_sha256: str | None = None,
    controller_options: dict[str, Any] | None = None,
    conditions: dict[str, float] | None = None,
    faults: dict[str, Any] | None = None,
    sample: int = -1,
    mode: str = "auto",
) -> RunConfig:
    """One run of a registered scenario with a registered controller.

    Parameters
    ----------
    scenario, controller : str
        Registry names (:data:`~nnpid_cosim.experiments.scenarios.SCENARIOS`,
        :data:`~nnpid_cosim.controllers.CONTROLLERS`).
    seed : int
        Seed of the controller's initial weights and of the measurement noise.
    plant : {"analytical", "fmu"}
        Which plant.
    t_end : float
        Duration (s). The protocol's default length
        (:data:`~nnpid_cosim.constants.DURATION`) stands for the scenario's own length, which
        is that default except for a task that needs longer (``repeated-steps``: its five
        moves of 1.5 s, 7.5 s); any other value is the run's length as given.
    fmu_path : path-like, optional
        The FMU for ``plant="fmu"`` (default the project's RobotArm4.fmu, built on demand).
    fmu_sha256 : str, optional
        SHA-256 of that file (computed when omitted).
    controller_options : dict, optional
        Settings that replace the registered controller's.
    conditions : dict, optional
        Values of the condition variables of :data:`~nnpid_cosim.experiments.sweep.VARIABLES`
        (``payload`` kg, ``disturbance_amplitude`` N m, ``disturbance_start`` s,
        ``disturbance_duration`` s, ``noise_sigma_deg`` deg) replacing the scenario's; a
        disturbance variable on a scenario without one starts from the default pulse.
    faults : dict, optional
        Fault fields of the scenario (``sensor_dropout``, ``stuck_actuator``,
        ``payload_change``).
    sample : int
        Index of the random draw (-1: none).
    mode : {"auto", "normal", "accelerated"}
        How the run is run (:attr:`RunConfig.mode`; not in its identity).

    Raises
    ------
    ValueError
        An unknown scenario, controller, plant, variable or mode, or the accelerated mode
        on the FMU plant.
    """
    from nnpid_cosim.controllers import controller_settings
    from nnpid_cosim.experiments.scenarios import (
        TorqueDisturbance,
        check_mode,
        check_plant,
        get_scenario,
    )

    base = get_scenario(scenario)
    stored = controller_settings(controller)
    check_plant(plant)
    check_mode(mode, plant)
    values = dict(conditions or {})
    for k in values:
        check_choice("condition", k, VARIABLES)
    fault_fields = ("sensor_dropout", "stuck_actuator", "payload_change")
    for k in faults or {}:
        check_choice("fault", k, fault_fields)
    payload = float(values.get("payload", base.payload))
    noise = float(values.get("noise_sigma_deg", base.noise_sigma_deg))
    dist = base.disturbance
    if any(k.startswith("disturbance_") for k in values):
        dist = dist or TorqueDisturbance()
    amp = start = duration = None
    if dist is not None:
        amp = float(values.get("disturbance_amplitude", dist.amplitude))
        start = float(values.get("disturbance_start", dist.start))
        duration = float(values.get("disturbance_duration", dist.duration))
    if plant == "fmu":
        if fmu_path is None:
            from nnpid_cosim.fmus import ensure_fmu

            fmu_path = Path(ensure_fmu()).resolve()
        fmu_path = str(fmu_path)
        fmu_sha256 = fmu_sha256 or _file_sha256(fmu_path)
    options = dict(controller_options or {})
    settings = {**stored, **options}
    return RunConfig(
        controller=controller,
        scenario=base.name,
        seed=int(seed),
        plant=plant,
        t_end=float(base.t_end if t_end == DURATION else t_end),
        payload=payload,
        disturbance_amplitude=amp,
        disturbance_start=start,
        disturbance_duration=duration,
        noise_sigma_deg=noise,
        controller_options=tuple(sorted((k, _freeze(v)) for k, v in options.items())),
        controller_settings=tuple(sorted((k, _freeze(v)) for k, v in settings.items())),
        q0=tuple(base.q0),
        q_ref=tuple(base.q_ref),
        fmu_path=None if plant != "fmu" else fmu_path,
        fmu_sha256=None if plant != "fmu" else fmu_sha256,
        sample=sample,
        faults=tuple(sorted((faults or {}).items())),
        mode=mode,
    )


#: the most runs one campaign may have (``sweep`` refuses a larger spec before expanding it)
MAX_RUNS = 10**7


def campaign_size(spec: SweepSpec) -> dict[str, int]:
    """Runs per controller of a spec, computed without expanding it (an upper bound:
    identical configurations, run once, are not subtracted)."""
    sizes = {}
    for ctrl in spec.controllers:
        n = len(spec.scenarios) * spec.samples * len(spec.seeds)
        for key, values in spec.grid.items():
            if _owner(key) in (None, ctrl):
                n *= len(values)
        sizes[ctrl] = n
    return sizes


def check_campaign_size(spec: SweepSpec, max_runs: int = MAX_RUNS) -> int:
    """The spec's number of runs (upper bound) after refusing, before anything is
    expanded, a campaign over ``max_runs`` runs (default :data:`MAX_RUNS`, 10^7) or runs
    over the sample limit of one run (:data:`nnpid_cosim.diagram.bounds.MAX_SAMPLES`).

    Raises
    ------
    SweepError
        Naming both numbers.
    """
    from nnpid_cosim.diagram.bounds import MAX_SAMPLES
    from nnpid_cosim.experiments.sweep.variables import SweepError

    total = sum(campaign_size(spec).values())
    if total > max_runs:
        raise SweepError(
            f"the spec has {total:,} runs ({len(spec.controllers)} controller(s) x "
            f"{len(spec.scenarios)} scenario(s) x {len(spec.seeds):,} seed(s) x the grid and "
            f"random draws), over the limit of {max_runs:,} runs per campaign; split it"
        )
    samples = round(spec.t_end / STEP) + 1
    if samples > MAX_SAMPLES:
        raise SweepError(
            f"t_end = {spec.t_end:g} s is {samples:,} samples of {STEP:g} s per run, over "
            f"the limit of {MAX_SAMPLES:,} samples per run; use a shorter t_end"
        )
    return total


def iter_configs(spec: SweepSpec) -> Iterator[RunConfig]:
    """Every run of a spec, in order, one at a time; identical configurations appear once.

    Nesting: controllers, scenarios, grid combinations (condition variables, then the
    controller's settings, each in spec order), random draws, seeds. Call
    :func:`check_campaign_size` first for a spec from outside.
    """
    fmu_path, fmu_sha = spec.fmu_path, None
    if spec.plant == "fmu":
        if fmu_path is None:
            from nnpid_cosim.fmus import ensure_fmu

            fmu_path = str(Path(ensure_fmu()).resolve())
        fmu_sha = _file_sha256(fmu_path)
    draws = _random_draws(spec)
    sampled = bool(spec.random)
    seen: set[str] = set()
    for ctrl in spec.controllers:
        axes = [(k, v) for k, v in spec.grid.items() if _owner(k) in (None, ctrl)]
        for scen_name in spec.scenarios:
            for combo in itertools.product(*(v for _, v in axes)):
                for index, draw in enumerate(draws):
                    values: dict[str, Any] = {
                        **spec.fixed,
                        **dict(zip([k for k, _ in axes], combo, strict=True)),
                        **draw,
                    }
                    conditions = {k: float(v) for k, v in values.items() if k in VARIABLES}
                    options = {
                        k.split(".", 1)[1]: v for k, v in values.items() if _owner(k) == ctrl
                    }
                    for seed in spec.seeds:
                        config = make_config(
                            scen_name, ctrl, int(seed), plant=spec.plant, t_end=spec.t_end,
                            fmu_path=fmu_path, fmu_sha256=fmu_sha, controller_options=options,
                            conditions=conditions, sample=index if sampled else -1,
                            mode=spec.mode,
                        )  # fmt: skip
                        run_id = config.run_id
                        if run_id not in seen:
                            seen.add(run_id)
                            yield config


def expand(spec: SweepSpec) -> list[RunConfig]:
    """Every run of a spec, in order, as a list (:func:`iter_configs`), after
    :func:`check_campaign_size` (SweepError for a campaign over the limits)."""
    check_campaign_size(spec)
    return list(iter_configs(spec))
