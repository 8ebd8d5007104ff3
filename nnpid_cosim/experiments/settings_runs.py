"""Which runs evaluate every tuned setting and replicate (``reproduce``'s settings x replicates).

The tuning record (:mod:`nnpid_cosim.experiments.tuning.replicates`) holds, per setting
(``paper``, ``projected``) and tuned controller, one entry per tuning replicate. An
:class:`EvaluationPair` is one setting and replicate index: the tuned controllers with that
replicate's settings, evaluated on the evaluation seeds against the controllers that are not
tuned per setting (the paper's and the SIMC PID, the baselines). A controller whose
replicate settings are the registered ones (:func:`nnpid_cosim.controllers.controller_settings`)
is the run of the main campaign already; the others run into
``OUT/settings/<setting>-<replicate>/`` (:func:`plan_pair_runs`): their store and metrics,
without traces (no output reads them; writing the CSV traces of the pairs' 2,900 runs took
a quarter of the default reproduce's CPU time and 1.8 GB).

The Stroud-rule ablation ``nnpid-ac-stroud`` (:data:`NOT_IN_PAIRS`) is not evaluated per
pair: it is NNPID-AC's registered settings with another cubature rule, compared in the main
campaign (its row of every table). Left out of the pairs, it costs no runs there (a quarter
of the pairs' runs when it was in them), and its registered-settings rows do not enter a
pair's comparisons either.

A record without settings is read as the ``projected`` setting with one replicate, 0
(``legacy``): its settings are the registered ones, so it adds no runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "NOT_IN_PAIRS",
    "EvaluationPair",
    "evaluation_pairs",
    "plan_pair_runs",
    "pair_folder",
    "run_pair_campaigns",
]


#: registered controllers that no setting-replicate pair evaluates (module docstring)
NOT_IN_PAIRS = frozenset({"nnpid-ac-stroud"})


@dataclass
class EvaluationPair:
    """One tuned setting and replicate, as ``reproduce`` evaluates it.

    Attributes
    ----------
    setting : str
        ``"paper"`` or ``"projected"``.
    replicate : int
        Replicate index (the sampler seed's position, 0-based).
    legacy : bool
        Read from a record written before the settings existed.
    options : dict
        controller -> class keyword arguments of this replicate.
    from_main : set of str
        Controllers whose settings are the registered ones: their rows are the main
        campaign's.
    """

    setting: str
    replicate: int
    legacy: bool = False
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    from_main: set[str] = field(default_factory=set)

    @property
    def label(self) -> str:
        """``"<setting>-<replicate>"``, the folder name of its runs."""
        return f"{self.setting}-{self.replicate}"


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    keys = set(a) | set(b)
    return all(_close(a.get(k), b.get(k)) for k in keys)


def _close(x: Any, y: Any) -> bool:
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_close(p, q) for p, q in zip(x, y, strict=True))
    return x == y


def evaluation_pairs(
    controllers: Sequence[str],
    record_path: str | Path | None = None,
    replicates: int | None = None,
):
    """The setting-replicate pairs of the tuning record, restricted to ``controllers``.

    Parameters
    ----------
    controllers : sequence of str
        The registry names being evaluated.
    record_path : path-like, optional
        The tuning record (default the package's ``data/tuning.json``).
    replicates : int, optional
        Evaluate only the first ``replicates`` replicates of each setting (``reproduce
        --quick``: 1); default every replicate.

    Returns
    -------
    list of EvaluationPair
        Ordered by setting (``paper``, ``projected``) and replicate; the controllers of
        :data:`NOT_IN_PAIRS` are in none.
    """
    from nnpid_cosim.controllers import controller_settings
    from nnpid_cosim.experiments.tuning.registry import TUNING_JSON
    from nnpid_cosim.experiments.tuning.replicates import load_replicates

    record = load_replicates(TUNING_JSON if record_path is None else record_path)
    pairs = []
    for setting in ("paper", "projected"):
        by_controller = record.get(setting, {})
        n = max((len(v) for v in by_controller.values()), default=0)
        for k in range(n if replicates is None else min(n, replicates)):
            pair = EvaluationPair(setting, k)
            for name, reps in by_controller.items():
                if k >= len(reps):
                    continue
                pair.legacy = pair.legacy or reps[k].legacy
                pair.options[name] = dict(reps[k].settings)
            pair.options = {c: o for c, o in pair.options.items()
                            if c in controllers and c not in NOT_IN_PAIRS}  # fmt: skip
            pair.from_main = {c for c, o in pair.options.items()
                              if _same(o, controller_settings(c))}  # fmt: skip
            if pair.options:
                pairs.append(pair)
    return pairs


def pair_folder(out: str | Path, pair: EvaluationPair) -> Path:
    """``OUT/settings/<setting>-<replicate>``: the store of a pair's own runs."""
    return Path(out) / "settings" / pair.label


def plan_pair_runs(
    pair: EvaluationPair,
    scenarios: Sequence[str],
    seeds: Sequence[int],
    seed_independent: Callable[[str, str], bool],
    **config: Any,
) -> tuple[list[Any], dict[str, str]]:
    """The runs of a pair's controllers that are not the main campaign's, and run id ->
    controller name; ``seed_independent(controller, scenario)`` says which run on the first
    seed only (``reproduce`` passes its own rule)."""
    from nnpid_cosim.experiments.sweep import make_config

    configs, names = [], {}
    for name, options in pair.options.items():
        if name in pair.from_main:
            continue
        for s in scenarios:
            for seed in seeds[:1] if seed_independent(name, s) else seeds:
                c = make_config(s, name, seed, controller_options=options, **config)
                configs.append(c)
                names[c.run_id] = name
    return configs, names


def run_pair_campaigns(out, controllers, scenarios, seeds, common, jobs, resume, progress,
                       interrupted, seed_independent, record=None,
                       replicates=None, pool=None):  # fmt: skip
    """Every tuned setting and replicate of the tuning record
    (:mod:`nnpid_cosim.experiments.settings_runs`; the first ``replicates`` of each setting
    if given) and the campaigns of the runs that are not the main campaign's, on the
    shared ``pool`` if given (a :class:`~nnpid_cosim.experiments.sweep.engines.WorkerPool`):
    ``([(pair, configs, names)], [campaign results])``."""
    from nnpid_cosim.experiments.sweep import run_campaign

    pairs, campaigns = [], []
    for pair in evaluation_pairs(controllers, record, replicates):
        configs, names = plan_pair_runs(pair, scenarios, seeds, seed_independent, **common)
        if configs and not interrupted:
            result = run_campaign(configs, pair_folder(out, pair), jobs=jobs, resume=resume,
                                  replace=True, traces=None, csv_views=False,
                                  progress=progress, pool=pool)  # fmt: skip
            campaigns.append(result)
            interrupted = result.interrupted
        elif configs:
            continue  # interrupted before: not run, not reported
        else:
            campaigns.append(_NoRuns())
        pairs.append((pair, configs, names))
    return pairs, campaigns


class _NoRuns:
    """The campaign of a pair whose runs are all the main campaign's."""

    interrupted = False
    failures: list = []
    results: list = []
    skipped = 0
