"""The outputs of every tuned setting and replicate: comparisons, verdicts, "holds in k of n".

For each :class:`~nnpid_cosim.experiments.settings_runs.EvaluationPair` (a setting and a
tuning replicate) the rows of its controllers (the main campaign's where its settings are the
registered ones, its own runs in ``settings/<setting>-<replicate>/metrics.csv`` otherwise)
join the rows of the controllers that are not tuned per setting; NNPID-AC is compared with
every baseline within the pair (:func:`~nnpid_cosim.analysis.statistics.comparison_rows`, its
own Holm families, the ``setting`` and ``replicate`` columns filled in) and every claim is
decided per pair. A claim **holds in k of n replicates** of a setting when its verdict
against the paper's baselines is ``supported`` in k of that setting's n pairs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "pair_rows",
    "evaluate_pairs",
    "settings_markdown",
    "settings_verdicts",
    "pair_outputs",
    "task_lengths",
]


def pair_rows(
    rows: Sequence[Mapping[str, Any]],
    pair: Any,
    own_rows: Sequence[Mapping[str, Any]],
    tuned: set[str],
) -> list[dict[str, Any]]:
    """The metrics rows of one pair: the untuned controllers' and the pair's controllers'.

    Parameters
    ----------
    rows : sequence of mappings
        The main campaign's rows (registered settings).
    pair : EvaluationPair
        The setting and replicate.
    own_rows : sequence of mappings
        The rows of the pair's own runs (controller names as registered).
    tuned : set of str
        Every controller that is tuned per setting in some pair (their main rows stand for
        the pair only where the pair's settings are the registered ones).

    The controllers that no pair evaluates
    (:data:`~nnpid_cosim.experiments.settings_runs.NOT_IN_PAIRS`) are in no pair's rows.
    """
    from nnpid_cosim.experiments.settings_runs import NOT_IN_PAIRS

    out = [dict(r) for r in rows if r["controller"] not in tuned | NOT_IN_PAIRS]
    out += [dict(r) for r in rows if r["controller"] in pair.from_main]
    out += [dict(r) for r in own_rows if r["controller"] in pair.options]
    return out


def evaluate_pairs(
    rows: Sequence[Mapping[str, Any]],
    pairs: Sequence[tuple[Any, Sequence[Mapping[str, Any]]]],
    *,
    plant: str,
    jobs: int = 1,
    registered: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, list[Any]], dict[str, list[dict[str, Any]]]]:
    """Comparisons and claims of every pair.

    Parameters
    ----------
    rows : sequence of mappings
        The main campaign's metrics rows.
    pairs : sequence of (EvaluationPair, own rows)
        Each pair with the rows of its own runs.
    plant : str
        The plant of the rows compared.
    jobs : int
        Worker processes for the pairs' comparisons
        (:func:`~nnpid_cosim.experiments.parallel_comparisons.comparison_rows_of`: the same
        rows as one pair after the other).
    registered : bool
        Also compare the main campaign's rows (setting ``registered``), on the same workers.

    Returns
    -------
    comparisons : list of dict
        The registered rows' comparisons (with ``registered``), then every pair's comparison
        rows (``setting``, ``replicate`` filled in).
    claims : dict
        pair label -> its :class:`~nnpid_cosim.analysis.claims.ClaimResult` list.
    metrics : dict
        pair label -> its metrics rows.
    """
    from nnpid_cosim.analysis.claims import evaluate_claims
    from nnpid_cosim.experiments.parallel_comparisons import Task, comparison_rows_of

    tuned = {c for pair, _ in pairs for c in pair.options}
    comparisons: list[dict[str, Any]] = []
    claims: dict[str, list[Any]] = {}
    metrics: dict[str, list[dict[str, Any]]] = {}
    compared = []
    for pair, own in pairs:
        mine = pair_rows(rows, pair, own, tuned)
        metrics[pair.label] = mine
        names = {str(r["controller"]) for r in mine}
        if "nnpid-ac" in names and len(names) >= 2:
            compared.append((pair, mine))
    tasks: list[Task] = [
        (mine, {"plant": plant, "setting": pair.setting, "replicate": pair.replicate})
        for pair, mine in compared
    ]
    if registered:
        tasks.insert(0, (rows, {"plant": plant, "setting": "registered"}))
    found_all = comparison_rows_of(tasks, jobs)
    if registered:
        comparisons += found_all.pop(0)
    for (pair, mine), found in zip(compared, found_all, strict=True):
        comparisons += found
        claims[pair.label] = evaluate_claims(found, mine)
    return comparisons, claims, metrics


def settings_markdown(
    pairs: Sequence[Any],
    claims: Mapping[str, Sequence[Any]],
    metrics: Mapping[str, Sequence[Mapping[str, Any]]],
    run_length_s: Mapping[str, float],
) -> str:
    """The ``claims.md`` section of the settings and replicates: a verdict per claim and pair,
    "holds in k of n replicates" per setting, and each pair's critic share in words."""
    from nnpid_cosim.analysis.learning_report import diagnostic_lines

    labels = [p.label for p in pairs if p.label in claims]
    if not labels:
        return ""
    lines = ["## Per setting and tuning replicate", ""]
    if any(p.legacy for p in pairs):
        lines += [
            "The registered tuning record predates the two settings: it is read as the "
            "`projected` setting with one replicate, 0 (its settings are the registered ones). "
            "The `paper` setting (no Kd projection) has not been tuned in it, and there is no "
            "tuning variability to count yet: rerun `nnpid-cosim tune --controller all "
            "--setting both --replicates 3 --register`.",
            "",
        ]
    settings = sorted({p.setting for p in pairs if p.label in claims})
    head = (
        "| claim | "
        + " | ".join(labels)
        + " | "
        + " | ".join(f"{s}: holds in" for s in settings)
        + " |"
    )
    lines += [head, "|---" * (1 + len(labels) + len(settings)) + "|"]
    first = claims[labels[0]]
    for i, result in enumerate(first):
        verdicts = [claims[label][i].verdict for label in labels]
        held = []
        for s in settings:
            held.append(_held(pairs, claims, i, s))
        lines.append(f"| {result.spec.statement} | " + " | ".join(verdicts) + " | "
                     + " | ".join(held) + " |")  # fmt: skip
    for p in pairs:
        if p.label not in metrics or p.from_main == set(p.options):
            continue  # the registered settings: their section is above
        text = f"setting `{p.setting}`, replicate {p.replicate}" + (
            " (legacy record)" if p.legacy else ""
        )
        found = diagnostic_lines(metrics[p.label], run_length_s, setting_text=text)
        lines += [""] + [x.replace("## ", "### ", 1) for x in found]
    return "\n".join(lines).rstrip() + "\n"


def _held(pairs: Sequence[Any], claims: Mapping[str, Sequence[Any]], i: int, setting: str) -> str:
    """ "k of n": claim i supported in k of the n pairs of ``setting`` where it was tested."""
    mine = [claims[p.label][i].verdict for p in pairs if p.setting == setting and p.label in claims]
    tested = [v for v in mine if v != "not tested"]
    if not tested:
        return "not tested"
    return f"{sum(v == 'supported' for v in tested)} of {len(tested)}"


def settings_verdicts(pairs: Sequence[Any], claims: Mapping[str, Sequence[Any]]) -> dict:
    """claim key -> {pair label: verdict, and "<setting>: holds in": "k of n"} (JSON)."""
    labels = [p.label for p in pairs if p.label in claims]
    out: dict[str, dict[str, str]] = {}
    if not labels:
        return out
    for i, result in enumerate(claims[labels[0]]):
        entry = {label: claims[label][i].verdict for label in labels}
        for s in sorted({p.setting for p in pairs if p.label in claims}):
            entry[f"{s}: holds in"] = _held(pairs, claims, i, s)
        out[result.spec.key] = entry
    return out


def task_lengths(scenarios: Sequence[str], t_end: float) -> dict[str, float]:
    """scenario -> run length (s): the campaign's, or the task's own where that is longer
    (repeated-steps runs 7.5 s)."""
    from nnpid_cosim.experiments.scenarios import get_scenario

    return {s: max(t_end, get_scenario(s).t_end) if t_end >= 5.0 else t_end for s in scenarios}


def pair_outputs(root: Path, rows, pairs, plant: str, t_end: float, read_rows,
                 jobs: int = 1) -> tuple:  # fmt: skip
    """(the registered settings' comparisons, every pair's comparisons, the settings text);
    the pairs compared on ``jobs`` worker processes (:func:`evaluate_pairs`)."""
    import json

    from nnpid_cosim.analysis.atomic import atomic_write_text
    from nnpid_cosim.analysis.statistics import comparison_rows
    from nnpid_cosim.experiments.settings_runs import NOT_IN_PAIRS, pair_folder

    if not pairs:
        main = comparison_rows(rows, plant=plant, setting="registered")
        return main, main, ""
    # read_rows(folder, configs, names): the stored rows of a pair's own runs
    data = [(p, read_rows(pair_folder(root, p), cfgs, names) if cfgs else [])
            for p, cfgs, names in pairs]  # fmt: skip
    # the registered settings may be one pair's; its rows are then the main comparisons,
    # unless the main campaign has controllers that no pair holds (NOT_IN_PAIRS)
    whole = [p for p, _ in data if p.from_main == set(p.options)]
    outside = NOT_IN_PAIRS & {str(r["controller"]) for r in rows}
    every, claims, metrics = evaluate_pairs(rows, data, plant=plant, jobs=jobs,
                                            registered=not whole or bool(outside))  # fmt: skip
    if whole and not outside:
        main = [r for r in every if (r["setting"], r["replicate"]) ==
                (whole[0].setting, whole[0].replicate)]  # fmt: skip
    else:
        main = [r for r in every if r["setting"] == "registered"]
    lengths = task_lengths(sorted({str(r["scenario"]) for r in rows}), t_end)
    text = settings_markdown([p for p, _ in data], claims, metrics, lengths)
    verdicts = settings_verdicts([p for p, _ in data], claims)
    atomic_write_text(root / "claims_settings.json", json.dumps(verdicts, indent=1))
    return main, every, text
