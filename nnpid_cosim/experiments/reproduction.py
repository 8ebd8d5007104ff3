"""The reproduction of the paper's experiments: plan the runs, run them, write the outputs.

The logic of ``nnpid-cosim reproduce`` (:mod:`nnpid_cosim.commands.reproduce` is its
command line: arguments, printing, exit codes). A preset of the campaign pipeline that
``sweep`` runs on (:func:`nnpid_cosim.experiments.sweep.run_campaign`): the same runs, store
(DIR/results/*.parquet), progress, traces and resume.

By default every scenario of the paper (no-load, disturbance, max-load, sensor-noise) and
every task (:data:`~nnpid_cosim.experiments.tasks.TASKS`) with every registered
controller on the 20 evaluation seeds 100-119 (:data:`~nnpid_cosim.constants.EVALUATION_SEEDS`),
on the analytical plant or the FMU, each run's trace in DIR/traces/. A controller whose
initial state does not depend on the seed (the fixed-gain PIDs; NNPID, which starts from the
PID's gains) on a scenario without measurement noise gives the same run on every seed: it
runs once (seed 100) and is compared by that single value (:func:`seed_independent`).
Beside them the claim variants of :mod:`nnpid_cosim.experiments.ablations` run into
DIR/ablations/ (metrics only; ``ablations=True`` adds every variant, with traces, which its
report reads), and every tuned setting and replicate into DIR/settings/
(:mod:`~nnpid_cosim.experiments.settings_runs`, metrics only). Finished runs are written as
they finish; ``resume=True`` skips them after an
interruption (Ctrl-C lets the runs in progress finish; a second Ctrl-C abandons them). A
diverged run is kept, marked ``diverged`` in metrics.csv and reported with its time; a failed
run is listed in failures.json. :func:`reproduce` returns the exit status: 1 if any run
failed, 130 if the campaign was interrupted (as ``sweep``; the finished runs are still
written).

The physical-limit problems (T_min) are solved by a worker process while the campaigns run
(:mod:`nnpid_cosim.experiments.physical_limits`). After the runs, Ctrl-C (while waiting for
them or while the outputs are written) stops at once with one line naming what was being
done and what was already written (:class:`OutputsInterrupted`). Every output file is
written atomically, complete or not at all; report.md and run.json, the last ones, are
removed when this phase starts, so an interrupted folder has neither. The runs are all in
the store: ``resume=True`` writes the outputs without running them again.

``mode`` (default ``auto``: accelerated on the analytical plant, normal on the FMU):
``accelerated`` runs every closed loop as one compiled C loop (the same results, bit for bit;
gcc compiles each diagram structure's small fused loop once, under a second, cached after;
the plant's and the laws' own libraries are shared with the normal mode; analytical plant
only), ``normal`` runs the Python master.

Outputs (:mod:`nnpid_cosim.experiments.report`): metrics.csv, table1.md (medians with bootstrap
95 % intervals), comparisons.csv, claims.md, figures (PNG and PDF), report.md, run.json
(:mod:`nnpid_cosim.experiments.run_record`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from ..constants import EVALUATION_SEEDS, STEP
from .run_record import controller_settings as _controller_settings
from .run_record import event_times as _event_times
from .run_record import json_default as _json_default
from .run_record import load_average as _load_average
from .run_record import run_record as _run_record
from .run_record import scenario_info as _scenario_info
from .run_record import variant_settings as _variant_settings
from .run_record import versions as _versions

__all__ = [
    "DEFAULT_SEEDS",
    "FIRST_SEED",
    "QUICK_DURATION",
    "QUICK_REPLICATES",
    "OutputsInterrupted",
    "reproduce",
    "plan_runs",
    "plan_variant_runs",
    "seed_independent",
]

#: Seeds of a default run: all evaluation seeds (100-119).
DEFAULT_SEEDS = len(EVALUATION_SEEDS)
FIRST_SEED = EVALUATION_SEEDS[0]

#: Duration of a run with --quick (s): long enough that the disturbance pulse (2 s) and the
#: payload change (2.5 s) happen inside it, with time to recover.
QUICK_DURATION = 3.0

#: Tuning replicates of each setting that --quick evaluates (the first; the default run
#: evaluates every replicate of the tuning record).
QUICK_REPLICATES = 1


class OutputsInterrupted(KeyboardInterrupt):
    """Ctrl-C after the runs, while ``reproduce`` solved the physical-limit problems or
    wrote its outputs.

    A KeyboardInterrupt, so code that stops on Ctrl-C still does. ``message`` is the one
    line the command prints: what was interrupted, what was written, how to finish.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def _snapshot(out: Path) -> dict[str, tuple[int, int]]:
    """Output file (name relative to ``out``) -> (inode, mtime in ns): the outputs of
    ``reproduce`` (top level, figures/, ablations/), not the store, traces or failures."""
    found = {}
    for folder in (out, out / "figures", out / "ablations"):
        if folder.is_dir():
            for path in folder.iterdir():
                if path.is_file() and not path.name.startswith("."):
                    st = path.stat()
                    found[path.relative_to(out).as_posix()] = (st.st_ino, st.st_mtime_ns)
    return found


def _interrupted_message(
    out: Path, stage: str, before: dict[str, tuple[int, int]], runs_complete: bool
) -> str:
    """The line printed after Ctrl-C during the outputs (see :class:`OutputsInterrupted`):
    the files written (replaced or new since ``before``) and how to finish."""
    after = _snapshot(out)
    written = sorted(n for n, key in after.items() if before.get(n) != key)
    names = [n for n in written if not n.startswith("figures/")]
    n_figures = len(written) - len(names)
    if n_figures:
        names.append(f"{n_figures} file(s) in figures/")
    missing = ", ".join(n for n in ("report.md", "run.json") if n not in written)
    done = f"written: {', '.join(names)} (not {missing})" if names else "nothing written yet"
    if runs_complete:
        finish = ("every run is in the store: rerun with --resume to write the outputs "
                  "without running again")  # fmt: skip
    else:
        finish = ("the finished runs are in the store: rerun with --resume to run the "
                  "others and write the outputs")  # fmt: skip
    return f"interrupted while {stage}: {done}; {finish}"


def seed_independent(controller: str, scenario: str) -> bool:
    """Whether a run of ``controller`` on ``scenario`` is the same on every seed.

    A controller's seed draws only its initial state (``JointController``: a run is a pure
    function of its seed), and a scenario's seed only its measurement noise. So a run does
    not depend on the seed when the scenario has no noise and the controller's initial state
    is the same for every seed, as the registry declares (``seed_dependent``, checked
    against the controllers' initial states by ``tests/test_registry.py``): the fixed-gain
    PIDs and baselines, and NNPID with its PID warm start.
    """
    from nnpid_cosim.controllers.registry import entry
    from nnpid_cosim.experiments.scenarios import get_scenario

    return get_scenario(scenario).noise_sigma_deg == 0.0 and not entry(controller).seed_dependent


def plan_runs(
    scenarios: list[str], controllers: list[str], seeds: list[int], **config: Any
) -> list[Any]:
    """The runs of the campaign: each scenario x controller x seed, a seed-independent
    controller (:func:`seed_independent`) on the first seed only."""
    from nnpid_cosim.experiments.sweep import make_config

    return [
        make_config(s, c, seed, **config)
        for s in scenarios
        for c in controllers
        for seed in (seeds[:1] if seed_independent(c, s) else seeds)
    ]


def plan_variant_runs(
    variants: list[str], scenarios: list[str], seeds: list[int], **config: Any
) -> tuple[list[Any], dict[str, str]]:
    """The runs of the variants (:mod:`nnpid_cosim.experiments.ablations`) and run id -> variant
    name."""
    from nnpid_cosim.experiments.ablations import VARIANTS
    from nnpid_cosim.experiments.sweep import make_config

    configs, names = [], {}
    for name in variants:
        variant = VARIANTS[name]
        for s in scenarios:
            for seed in seeds:
                c = make_config(s, variant.controller, seed,
                                controller_options=variant.options, **config)  # fmt: skip
                configs.append(c)
                names[c.run_id] = name
    return configs, names


def reproduce(out: Path, **options: Any) -> tuple[dict[str, Any], int]:
    """Run the campaign and write every output under the folder lock of ``out``; returns
    (run.json content, exit status).

    The lock (``out/.sweep.lock``, :func:`~nnpid_cosim.experiments.sweep.folder_lock`) is
    held from the first run to the last output, so a second ``reproduce`` into the same
    folder is refused (SweepError naming the process) instead of mixing its runs and
    outputs with this one's. ``options`` are those of :func:`_reproduce_locked`.
    """
    from nnpid_cosim.experiments.sweep.campaign import folder_lock

    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        return _reproduce_locked(out, **options)


@dataclasses.dataclass
class _Campaigns:
    """The campaigns of one reproduction: the main one, the variants', the settings'."""

    common: dict[str, Any]
    configs: list[Any]
    campaign: Any
    variant_names: list[str]
    variant_configs: list[Any]
    variant_of: dict[str, str]
    variants: Any
    pairs: list[Any]
    pair_campaigns: list[Any]

    @property
    def interrupted(self) -> bool:
        """Whether any of the campaigns was interrupted."""
        interrupted = self.campaign.interrupted or bool(self.variants and self.variants.interrupted)
        return interrupted or any(c.interrupted for c in self.pair_campaigns)

    @property
    def failures(self) -> list[Any]:
        """The failed runs of every campaign."""
        failures = self.campaign.failures + (self.variants.failures if self.variants else [])
        return failures + [f for c in self.pair_campaigns for f in c.failures]


def _reproduce_locked(
    out: Path,
    *,
    plant: str = "analytical",
    seeds: list[int],
    t_end: float,
    jobs: int,
    scenarios: list[str],
    controllers: list[str],
    resume: bool = False,
    physical_limit: bool = True,
    quick: bool = False,
    ablations: bool = False,
    progress: bool = True,
    mode: str = "auto",
    tuning_record: Path | None = None,
) -> tuple[dict[str, Any], int]:
    """Run the campaign and write every output; returns (run.json content, exit status).

    Without ``resume`` the results of an earlier campaign in ``out`` are replaced. ``mode``
    is the run mode of every run (:data:`~nnpid_cosim.diagram.core.RUN_MODES`).
    ``tuning_record`` is the tuning record whose settings and replicates are evaluated
    (default the package's registered ``data/tuning.json``).
    """
    from nnpid_cosim.experiments.physical_limits import start_physical_limits
    from nnpid_cosim.experiments.sweep.interrupt import OutputsInterruptGuard

    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    # the physical limits depend on no run: solved by a worker while the campaigns run
    limits = start_physical_limits(scenarios) if physical_limit else None
    try:
        runs = _run_campaigns(out, plant=plant, seeds=seeds, t_end=t_end, jobs=jobs,
                              scenarios=scenarios, controllers=controllers, resume=resume,
                              ablations=ablations, progress=progress, mode=mode,
                              tuning_record=tuning_record,
                              replicates=QUICK_REPLICATES if quick else None)  # fmt: skip
    except BaseException:
        if limits is not None:
            limits.cancel()
        raise
    interrupted, failures = runs.interrupted, runs.failures
    # the outputs: Ctrl-C stops at once; run.json and report.md, written last, go first
    (out / "run.json").unlink(missing_ok=True)
    (out / "report.md").unlink(missing_ok=True)
    before = _snapshot(out)
    stage = "solving the physical-limit problems"
    with OutputsInterruptGuard() as sigint:
        try:
            t_min: dict[str, float] = {}
            if limits is not None and runs.campaign.interrupted:
                limits.cancel()
            elif limits is not None:
                t_min = limits.result()
            stage = "writing the outputs"
            run_info = _write_outputs(out, runs, t_min=t_min, seeds=seeds, scenarios=scenarios,
                                      controllers=controllers, quick=quick, jobs=jobs,
                                      tuning_record=tuning_record, started=started)  # fmt: skip
            if sigint.requested:  # a Ctrl-C swallowed on the way
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            message = _interrupted_message(out, stage, before, not (interrupted or failures))
            raise OutputsInterrupted(message) from None
    status = 130 if interrupted else 1 if failures else 0
    return run_info, status


def _run_campaigns(
    out: Path,
    *,
    plant: str,
    seeds: list[int],
    t_end: float,
    jobs: int,
    scenarios: list[str],
    controllers: list[str],
    resume: bool,
    ablations: bool,
    progress: bool,
    mode: str,
    tuning_record: Path | None,
    replicates: int | None = None,
) -> _Campaigns:
    """Run the main campaign into ``out``, the variants' into ``out/ablations`` and the
    settings' replicates (:func:`~nnpid_cosim.experiments.settings_runs.run_pair_campaigns`;
    the first ``replicates`` of each setting if given), all on one pool of ``jobs`` workers
    (:class:`~nnpid_cosim.experiments.sweep.engines.WorkerPool`)."""
    from nnpid_cosim.experiments.sweep import run_campaign
    from nnpid_cosim.experiments.sweep.engines import WorkerPool

    from ..plants import ArmPlant

    fmu_path = None
    if plant == "fmu":
        from ..fmus import ensure_fmu

        fmu_path = str(ensure_fmu())
    else:
        ArmPlant()  # compile (or load) the plant's C once, before the workers start

    common: dict[str, Any] = {"plant": plant, "t_end": t_end, "fmu_path": fmu_path,
                              "mode": mode}  # fmt: skip
    configs = plan_runs(scenarios, controllers, seeds, **common)
    with WorkerPool(jobs) as pool:  # one set of workers for every campaign
        run = functools.partial(run_campaign, jobs=jobs, resume=resume, replace=True,
                                progress=progress, pool=pool)  # fmt: skip
        return _run_all(out, run, configs, common, scenarios, controllers, seeds, ablations,
                        resume, progress, jobs, tuning_record, replicates, pool)  # fmt: skip


def _run_all(out, run, configs, common, scenarios, controllers, seeds, ablations, resume,
             progress, jobs, tuning_record, replicates, pool) -> _Campaigns:  # fmt: skip
    """The campaigns of :func:`_run_campaigns`, each ``run`` (run_campaign on the shared
    ``pool``)."""
    from nnpid_cosim.experiments.ablations import (
        ABLATION_SCENARIOS,
        ABLATION_VARIANTS,
        CLAIM_SCENARIOS,
        CLAIM_VARIANTS,
    )
    from nnpid_cosim.experiments.settings_runs import run_pair_campaigns

    campaign = run(configs, out)

    variant_names = list(ABLATION_VARIANTS if ablations else CLAIM_VARIANTS)
    variant_scenarios = [s for s in (ABLATION_SCENARIOS if ablations else CLAIM_SCENARIOS)
                         if s in scenarios]  # fmt: skip
    variant_configs: list[Any] = []
    variant_of: dict[str, str] = {}
    variants = None
    if "nnpid-ac" in controllers and variant_scenarios and not campaign.interrupted:
        variant_configs, variant_of = plan_variant_runs(
            variant_names, variant_scenarios, seeds, **common
        )
        # the traces of the variants: read by the --ablations report (when and how a
        # variant leaves the task); the claims' variants are decided on their metrics
        variants = run(variant_configs, out / "ablations",
                       traces="run_id" if ablations else None, csv_views=False)  # fmt: skip

    pairs, pair_campaigns = run_pair_campaigns(out, controllers, scenarios, seeds, common, jobs,
                                               resume, progress, campaign.interrupted,
                                               seed_independent, tuning_record,
                                               replicates, pool)  # fmt: skip
    return _Campaigns(common, configs, campaign, variant_names, variant_configs, variant_of,
                      variants, pairs, pair_campaigns)  # fmt: skip


def _write_outputs(
    out: Path,
    runs: _Campaigns,
    *,
    t_min: dict[str, float],
    seeds: list[int],
    scenarios: list[str],
    controllers: list[str],
    quick: bool,
    jobs: int,
    tuning_record: Path | None,
    started: float,
) -> dict[str, Any]:
    """Write the outputs (:func:`~nnpid_cosim.experiments.report.write_outputs`), then
    run.json, the last one; returns run.json's content."""
    from nnpid_cosim.experiments.report import write_outputs

    from ..analysis.atomic import atomic_write_text

    plant, fmu_path = runs.common["plant"], runs.common["fmu_path"]
    files = write_outputs(
        out, configs=runs.configs, variant_configs=runs.variant_configs,
        variant_of=runs.variant_of, seeds=seeds, scenarios=scenarios, t_min=t_min or None,
        event_times=_event_times(scenarios), plant=plant,
        fmu_path=fmu_path, t_end=runs.common["t_end"], pairs=runs.pairs, jobs=jobs,
    )  # fmt: skip
    run_info = _run_info(runs, t_min=t_min, seeds=seeds, scenarios=scenarios,
                         controllers=controllers, quick=quick, jobs=jobs,
                         tuning_record=tuning_record)  # fmt: skip
    run_info["files"] = {k: str(v) for k, v in files.items()}
    run_info["total_wall_time_s"] = round(time.perf_counter() - started, 2)
    atomic_write_text(out / "run.json", json.dumps(run_info, indent=2, default=_json_default))
    return run_info


def _run_info(
    runs: _Campaigns,
    *,
    t_min: dict[str, float],
    seeds: list[int],
    scenarios: list[str],
    controllers: list[str],
    quick: bool,
    jobs: int,
    tuning_record: Path | None,
) -> dict[str, Any]:
    """run.json's content but its ``files`` and ``total_wall_time_s``: versions, machine,
    plant, scenarios, controllers, settings, seeds and every run."""
    from nnpid_cosim.experiments.scenarios import get_scenario

    variants, pairs = runs.variants, runs.pairs
    return {
        "command": "nnpid-cosim reproduce",
        "versions": _versions(),
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average_1_5_15_min": _load_average(),
        },  # fmt: skip
        "plant": runs.common["plant"],
        "mode": runs.common["mode"],
        "fmu": runs.common["fmu_path"],
        "scenarios": {n: _scenario_info(get_scenario(n)) for n in scenarios},
        "controllers": controllers,
        "controller_settings": _controller_settings(controllers),
        "variants": _variant_settings(runs.variant_names if runs.variant_configs else []),
        "tuning_record": str(tuning_record) if tuning_record else "registered",
        "settings_replicates": [
            {
                "setting": p.setting,
                "replicate": p.replicate,
                "legacy": p.legacy,
                "options": p.options,
                "from_main_campaign": sorted(p.from_main),
                "runs": len(cfgs),
            }
            for p, cfgs, _ in pairs
        ],  # fmt: skip
        "seeds": seeds,
        "seed_independent_runs": sorted(
            {
                f"{c.scenario}/{c.controller}"
                for c in runs.configs
                if seed_independent(c.controller, c.scenario)
            }
        ),
        "quick": quick,
        "t_end_s": runs.common["t_end"],
        "step_s": STEP,
        "jobs": jobs,
        "t_min_s": t_min,
        "runs": [_run_record(r) for r in runs.campaign.results],
        "variant_runs": [
            _run_record(r, runs.variant_of) for r in (variants.results if variants else [])
        ]
        + [
            _run_record(r, names)
            for (_, _, names), c in zip(pairs, runs.pair_campaigns, strict=True)
            for r in c.results
        ],  # fmt: skip
        "skipped_on_resume": runs.campaign.skipped
        + (variants.skipped if variants else 0)
        + sum(c.skipped for c in runs.pair_campaigns),
        "interrupted": runs.interrupted,
    }
