"""What the learners' diagnostics say, in words: the critic's share and the negative gains.

From the ``metrics.csv`` columns ``critic_share`` and ``negative_kp_time_s``
(:func:`nnpid_cosim.analysis.registry.controller_diagnostic_rows`):

The critic's share (:func:`critic_share_summary`)
    The median of NNPID-AC's ``critic_share`` over every run and joint of the evaluation;
    below :data:`CRITIC_SHARE_FLOOR` (5 %) the tuned setting has left the critic without a
    say: the innovation is about the actor's own error :math:`\\kappa s e`, as in CKF-NNPID,
    and a comparison of the two is a comparison of two filter learners, not of the
    actor-critic idea. ``claims.md`` says so in words (:func:`diagnostic_lines`).
Never-excited joints (:func:`negative_kp_cells`)
    A run in which a joint's effective Kp stays negative (positive feedback) for at least
    :data:`KEPT_FRACTION` of the run is a joint whose random initial weights were never
    corrected; each scenario, controller and joint where that happens on some seed is
    listed, with the number of such seeds and the longest such time (s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "CRITIC_SHARE_FLOOR",
    "KEPT_FRACTION",
    "critic_share_summary",
    "negative_kp_cells",
    "diagnostic_lines",
]

#: Below this median share (dimensionless) the critic counts as switched off.
CRITIC_SHARE_FLOOR: float = 0.05

#: A negative Kp for at least this fraction of a run counts as kept for the run.
KEPT_FRACTION: float = 0.95


def _finite(values: Sequence[Any]) -> np.ndarray:
    arr = np.array([float(v) for v in values], dtype=float)
    return arr[np.isfinite(arr)]


def critic_share_summary(
    metrics: Sequence[Mapping[str, Any]], controller: str = "nnpid-ac"
) -> dict[str, Any]:
    """The median, quartiles and range of ``controller``'s ``critic_share`` over its rows.

    Returns
    -------
    dict
        ``n`` (rows with a finite share), ``median``, ``q25``, ``q75``, ``min``, ``max``
        (dimensionless; NaN without rows), ``by_scenario`` (scenario -> median), and
        ``switched_off`` (the median below :data:`CRITIC_SHARE_FLOOR`).
    """
    rows = [r for r in metrics if r.get("controller") == controller and "critic_share" in r]
    values = _finite([r["critic_share"] for r in rows])
    nan = math.nan
    if values.size == 0:
        return {"n": 0, "median": nan, "q25": nan, "q75": nan, "min": nan, "max": nan,
                "by_scenario": {}, "switched_off": False}  # fmt: skip
    by_scenario = {}
    for name in sorted({str(r["scenario"]) for r in rows}):
        v = _finite([r["critic_share"] for r in rows if r["scenario"] == name])
        if v.size:
            by_scenario[name] = float(np.median(v))
    median = float(np.median(values))
    return {
        "n": int(values.size),
        "median": median,
        "q25": float(np.percentile(values, 25)),
        "q75": float(np.percentile(values, 75)),
        "min": float(values.min()),
        "max": float(values.max()),
        "by_scenario": by_scenario,
        "switched_off": median < CRITIC_SHARE_FLOOR,
    }


def negative_kp_cells(
    metrics: Sequence[Mapping[str, Any]], run_length_s: Mapping[str, float]
) -> list[dict[str, Any]]:
    """Scenario, controller and joint cells where some run keeps Kp < 0 for the whole run.

    Parameters
    ----------
    metrics : sequence of mappings
        Rows of ``metrics.csv``.
    run_length_s : mapping
        scenario -> length of its runs (s).

    Returns
    -------
    list of dict
        ``scenario``, ``controller``, ``joint``, ``seeds`` (the seeds with Kp < 0 for at least
        :data:`KEPT_FRACTION` of the run), ``runs`` (runs in the cell), ``longest_s``.
    """
    cells: dict[tuple[str, str, int], list[tuple[int, float]]] = {}
    for r in metrics:
        value = float(r.get("negative_kp_time_s", math.nan))
        key = (str(r["scenario"]), str(r["controller"]), int(r["joint"]))
        cells.setdefault(key, []).append((int(r["seed"]), value))
    out = []
    for (scenario, controller, joint), runs in sorted(cells.items()):
        length = run_length_s.get(scenario, math.nan)
        kept = [s for s, v in runs if math.isfinite(v) and v >= KEPT_FRACTION * length]
        if kept:
            out.append({"scenario": scenario, "controller": controller, "joint": joint,
                        "seeds": sorted(kept), "runs": len(runs),
                        "longest_s": max(v for _, v in runs if math.isfinite(v))})  # fmt: skip
    return out


def diagnostic_lines(
    metrics: Sequence[Mapping[str, Any]],
    run_length_s: Mapping[str, float],
    *,
    setting_text: str = "",
) -> list[str]:
    """The ``claims.md`` section on the critic's share and the never-excited joints.

    Parameters
    ----------
    metrics : sequence of mappings
        Rows of ``metrics.csv`` (of one setting and replicate).
    run_length_s : mapping
        scenario -> run length (s).
    setting_text : str
        Which tuned setting the rows come from, for the wording.
    """
    share = critic_share_summary(metrics)
    where = f" ({setting_text})" if setting_text else ""
    lines = [f"## The critic's share and the never-excited joints{where}", ""]
    if share["n"] == 0:
        lines.append("No NNPID-AC runs with a critic share in this run.")
    else:
        lines.append(
            f"NNPID-AC's critic share (RMS of the critic's part of the filter innovation over "
            f"the RMS of the whole innovation, per run and joint): median "
            f"{100 * share['median']:.2f} % (quartiles {100 * share['q25']:.2f}-"
            f"{100 * share['q75']:.2f} %, range {100 * share['min']:.2f}-"
            f"{100 * share['max']:.2f} %, {share['n']} runs x joints)."
        )
        if share["switched_off"]:
            lines += [
                "",
                f"**This setting leaves the critic below {100 * CRITIC_SHARE_FLOOR:.0f} % of the "
                "innovation: the critic is in effect switched off.** The filter is driven by the "
                "actor's own error (kappa s e) as in Hybrid CKF-NNPID, so a comparison of "
                "NNPID-AC with CKF-NNPID here compares two filter learners, not the "
                "actor-critic idea.",
            ]
        by = ", ".join(f"{k} {100 * v:.2f} %" for k, v in share["by_scenario"].items())
        lines += ["", f"Median per scenario: {by}."]
    cells = negative_kp_cells(metrics, run_length_s)
    lines.append("")
    if not cells:
        lines.append(f"No run keeps an effective Kp < 0 for {100 * KEPT_FRACTION:.0f} % of its "
                     "length or more.")  # fmt: skip
    else:
        lines += [
            f"Joints whose effective Kp stays negative (positive feedback) for at least "
            f"{100 * KEPT_FRACTION:.0f} % of a run: the random initial weights are never "
            "corrected there.",
            "",
            "| scenario | controller | joint | seeds | longest (s) |",
            "|---|---|---:|---|---:|",
        ]
        for c in cells:
            seeds = ", ".join(str(s) for s in c["seeds"])
            lines.append(
                f"| {c['scenario']} | {c['controller']} | {c['joint']} | "
                f"{len(c['seeds'])}/{c['runs']}: {seeds} | {c['longest_s']:.3f} |"
            )
    return lines
