"""Many seeds of one scenario in one call: :func:`run_scenario_batch`.

The runs of one scenario, controller and settings that differ only in their seed share a
diagram structure: the diagram is built once and its runs are variants of it
(:meth:`~nnpid_cosim.diagram.Diagram.run_batch`): the controller's seed (its initial
weights) and the measurement noise's seed (:func:`~.scenarios.noise_seed` of the run's
seed). Each :class:`~.scenarios.ScenarioRun` equals ``run_scenario`` of its seed, bit for
bit; the tuner and the sweep use it for the seeds of one setting.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..blocks.base import Block
from ..constants import STEP
from ..diagram import SimulationError
from ..diagram.errors import run_status_of
from ..run_status import RunStatus
from .scenarios import (
    Scenario,
    ScenarioRun,
    build_diagram,
    check_mode,
    check_plant,
    get_scenario,
    noise_seed,
    scenario_record,
)

__all__ = ["run_scenario_batch"]


def _variant(seed: int, blocks: Mapping[str, Any]) -> dict[str, Any]:
    variant: dict[str, Any] = {"controller.seed": int(seed)}
    if "sensor" in blocks:
        variant["sensor.seed"] = noise_seed(seed)
    return variant


def run_scenario_batch(
    scenario: str | Scenario,
    controller: str | Block,
    seeds: Sequence[int],
    *,
    plant: str = "analytical",
    t_end: float | None = None,
    step: float = STEP,
    fmu_path: str | Path | None = None,
    controller_options: Mapping[str, Any] | None = None,
    mode: str = "auto",
    jobs: int = 1,
) -> list[ScenarioRun]:
    """The runs of ``seeds`` (ints >= 0) of one scenario and controller, in their order.

    The parameters are those of :func:`~.scenarios.run_scenario` (``controller`` a
    registered name or a controller block, whose ``seed`` each run sets), with ``seeds``
    instead of ``seed`` and ``jobs`` threads for the compiled runs. Each run equals
    ``run_scenario(..., seed=s)`` (traces, status, error); its ``controller_block`` is None
    (the runs share one block, which holds the last run's state).
    """
    scenario = get_scenario(scenario)
    check_plant(plant)
    check_mode(mode, plant)
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    t_end = scenario.t_end if t_end is None else float(t_end)
    name = controller if isinstance(controller, str) else type(controller).__name__
    diagram = build_diagram(
        scenario, controller, plant=plant, seed=seeds[0], step=step, fmu_path=fmu_path,
        controller_options=controller_options,
    )  # fmt: skip
    record = scenario_record(diagram)
    variants = [_variant(s, diagram.blocks) for s in seeds]
    items = diagram.run_batch(t_end, variants, record=record, mode=mode, jobs=jobs)
    runs = []
    for seed, item in zip(seeds, items, strict=True):
        error: str | None = None
        error_record: dict | None = None
        status = RunStatus.OK
        if isinstance(item, SimulationError):
            assert item.result is not None  # run_batch returns only errors with a result
            result, error, error_record = item.result, str(item), item.to_dict()
            status = run_status_of(item)
        else:
            result = item
        runs.append(ScenarioRun(
            scenario=scenario.name, controller=name, plant=plant, seed=seed,
            status=status, error=error, error_record=error_record,
            wall_time=float(getattr(result, "wall_time", 0.0)), controller_block=None,
            signals=result,
        ))  # fmt: skip
    return runs
