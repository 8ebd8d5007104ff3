"""The warm-started learners compared: the learning rules from equal knowledge.

With ``reproduce --ablations`` the variants ``nnpid-ac-pid-init`` and ``ckf-nnpid-pid-init``
(:data:`~nnpid_cosim.experiments.ablations.WARM_START_VARIANTS`) start from the paper's PID
gains, as NNPID always does; :func:`warm_start_comparisons` pairs the warm-started NNPID-AC
with the other two by seed (``ablations/warm_start_comparisons.csv``, the columns of
``comparisons.csv``).
"""

from __future__ import annotations

from nnpid_cosim.analysis.statistics import comparison_rows

__all__ = ["warm_start_comparisons"]


def warm_start_comparisons(rows: list, variant_rows: list, plant: str) -> list[dict[str, object]]:
    """The warm-started NNPID-AC against the warm-started CKF-NNPID and NNPID (which starts
    from the PID's gains too): the learning rules from equal knowledge."""
    from nnpid_cosim.experiments.ablations import WARM_START_VARIANTS

    have = {str(r["controller"]) for r in variant_rows}
    if not set(WARM_START_VARIANTS) <= have:
        return []
    scen = {str(r["scenario"]) for r in variant_rows if r["controller"] in WARM_START_VARIANTS}
    pool = [r for r in variant_rows if r["controller"] in WARM_START_VARIANTS]
    pool += [r for r in rows if r["controller"] == "nnpid" and r["scenario"] in scen]
    baselines = sorted({str(r["controller"]) for r in pool} - {WARM_START_VARIANTS[0]})
    return comparison_rows(pool, controller=WARM_START_VARIANTS[0], baselines=baselines,
                           plant=plant, setting="registered")  # fmt: skip
