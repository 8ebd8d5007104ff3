"""Sweeps: many closed-loop runs over seeds and conditions, locally or on a Dask cluster.

A sweep spec (TOML) names the controllers and scenarios and what to vary; every
combination is one run, measured with the metrics of ``nnpid-cosim reproduce`` (per joint,
docs/architecture.md section 6)::

    name = "payload"                      # optional: titles of tables and figures
    description = "overshoot against payload"
    controllers = ["pid", "nnpid-ac"]     # registry names (nnpid_cosim.controllers)
    scenarios = ["max-load"]              # scenario names (nnpid_cosim.experiments.scenarios)
    seeds = { first = 100, count = 20 }   # or a list: seeds = [100, 101, 102]

    [run]
    t_end = 2.0                           # s (default 5)
    plant = "analytical"                  # or "fmu"
    fmu = "RobotArm4.fmu"                 # optional, relative to the spec file
    traces = false                        # true: DIR/traces/<run_id>.csv per run

    [fixed]                               # one value for every run
    noise_sigma_deg = 0.01
    nnpid-ac.rule = "jia5"                # a controller's setting: <controller>.<name>

    [grid]                                # every combination of these values
    payload = [0.0, 0.5, 1.0, 1.5, 2.0]
    nnpid-ac.q = [1e-6, 1e-5]

    [random]                              # `samples` draws, seeded by `seed`
    samples = 8
    seed = 1
    disturbance_start = { uniform = [1.0, 3.0] }
    nnpid-ac.kappa = { loguniform = [5.0, 50.0] }
    nnpid-ac.time_update = { choice = ["cholesky", "tria"] }

    [summary]
    metrics = ["overshoot_pct", "settling_time_s", "e_ss_deg", "iae_deg_s"]   # figures
    joints = [1, 2, 3, 4]

Variables (:data:`VARIABLES`): ``payload`` (kg), ``disturbance_amplitude`` (N m),
``disturbance_start`` (s), ``disturbance_duration`` (s), ``noise_sigma_deg`` (deg), and the
settings of a listed controller as ``<controller>.<keyword>`` (the keyword arguments of its
class; ``seed`` comes from ``seeds`` and ``ts`` is the 1 ms communication step). A scenario
without a disturbance that is given a disturbance variable gets the default pulse
(-10 N m at 2 s for 50 ms) with those fields replaced. A variable appears in at most one of
``[fixed]``, ``[grid]``, ``[random]``. Random distributions (:data:`DISTRIBUTIONS`):
``uniform = [low, high]``, ``loguniform = [low, high]`` (low > 0) and ``choice = [v, ...]``;
each variable draws from its own stream ``numpy.random.default_rng([seed, crc32(name)])``,
so the draws depend only on the spec. Unknown keys and bad values are :class:`SpecError`\\ s
naming the file and line and listing what is accepted.

Runs: controllers x scenarios x grid combinations (a controller's own settings only for
that controller) x random draws x seeds, in that nesting order (:func:`expand`). Each run
is a :class:`RunConfig` whose ``run_id`` is a hash of its full configuration (controller
name and effective settings, scenario fields, plant, t_end, seed): identical configurations
are one run. :func:`run_config` is the worker; it never raises, and it holds a process-wide
lock, because the compiled plant step keeps its work buffers per process (two runs in two
threads of one process would corrupt each other; measured).

Output folder ``DIR`` (:func:`run_sweep`)::

    DIR/spec.toml              the spec of the latest session
    DIR/results/part-*.parquet 4 rows (joints) per finished run (status ok or diverged),
                               with the run's configuration; each part file is written to a
                               temporary name, fsynced and renamed, so a crash never
                               corrupts earlier results; finished runs are flushed at least
                               every ``flush_seconds`` s
    DIR/failures/part-*.parquet one row per failed attempt: configuration, error, traceback
    DIR/traces/<run_id>.csv    with ``traces = true``: t (s), r1..r4, q1..q4 (deg), u1..u4 (V)
    DIR/summary.csv, summary_overall.csv, summary.md, figures/*.png, sweep.json

``resume=True`` runs exactly the runs of the spec whose ``run_id`` is not in ``results/``
(a run that failed before is tried again; with traces, also a run whose trace file is
missing, whose new rows then replace the stored ones); nothing is duplicated or lost, also when the
master was killed (runs not flushed yet are simply run again) or workers died (the local
pool is restarted; Dask reschedules). A run in flight when a worker process died three
times is recorded as failed.

The pipeline is shared with ``nnpid-cosim reproduce``: :func:`run_campaign` runs any list
of :class:`RunConfig` (:func:`make_config` builds one from a scenario and a controller
name) with the same worker, engines, progress meter, trace writer
(:mod:`nnpid_cosim.traces`), store and resume; :func:`run_sweep` is its sweep preset, and
``reproduce`` another (traces named ``<scenario>_<controller>_seed<k>.csv``, plus
``metrics.csv`` and ``failures.json`` written from the same results).

Engines: ``jobs=1`` runs in this process; ``jobs > 1`` a pool of processes forked from a
fork server (at most ``jobs`` runs in flight, so after Ctrl-C no new run starts);
``scheduler="tcp://host:8786"`` an existing Dask distributed cluster (start its workers with
``--nthreads 1``: runs in one worker process are serialised anyway). The results are the
same bit for bit, whichever engine ran them.
"""

from __future__ import annotations

from nnpid_cosim.experiments.sweep.campaign import SweepResult, run_campaign, run_sweep, trace_path
from nnpid_cosim.experiments.sweep.expand import RunConfig, expand, make_config
from nnpid_cosim.experiments.sweep.figures import sweep_figures
from nnpid_cosim.experiments.sweep.spec import (
    DEFAULT_FIGURE_METRICS,
    DISTRIBUTIONS,
    METRIC_LABELS,
    VARIABLES,
    SpecError,
    SweepError,
    SweepSpec,
    load_spec,
    loads_spec,
)
from nnpid_cosim.experiments.sweep.stats import percentile, summarize_sweep
from nnpid_cosim.experiments.sweep.store import ResultStore
from nnpid_cosim.experiments.sweep.summary import summary_markdown, write_summary
from nnpid_cosim.experiments.sweep.worker import RunResult, code_version, run_config

__all__ = [
    "VARIABLES",
    "DISTRIBUTIONS",
    "METRIC_LABELS",
    "DEFAULT_FIGURE_METRICS",
    "SpecError",
    "SweepError",
    "SweepSpec",
    "RunConfig",
    "RunResult",
    "SweepResult",
    "load_spec",
    "loads_spec",
    "expand",
    "make_config",
    "run_campaign",
    "trace_path",
    "run_config",
    "code_version",
    "ResultStore",
    "run_sweep",
    "percentile",
    "summarize_sweep",
    "summary_markdown",
    "write_summary",
    "sweep_figures",
]
