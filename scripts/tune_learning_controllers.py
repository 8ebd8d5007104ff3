"""Choose the hyperparameters of the learning controllers (and report the pid-tuned gains).

Protocol (``architecture.md`` section 5, fairness rule): every learning controller gets ONE
set of hyperparameters, fixed for all joints and scenarios, chosen on the ``no-load``
benchmark with seeds 0-4 only. The benchmark: analytical arm (``ArmPlant``, Radau IIA,
h = 1 ms), payload 0 kg, q0 = [0, -90, 0, 0] deg at rest, a step to
q_ref = [45, -30, 60, 30] deg at t = 0, no disturbance, no noise, y = q, 5 s, Ts = 1 ms
(controller output held over each 1 ms plant step). The loop is written out here because
it is all the ``no-load`` scenario is.

Objective of one run (seed s), per joint j:
``IAE_j`` (deg s), ``tail_j`` = max |e_j| over the last 0.5 s (deg), ``chatter_j`` = std of
u_j over the last 0.5 s (V). Score of a configuration::

    score = max over seeds of  sum_j (IAE_j + 10 tail_j + 5 chatter_j)

A configuration is infeasible (score = inf) if any seed leaves a joint more than 1 deg from
its target at t = 5 s or produces a non-finite state. The smallest score wins; ties go to
the first in grid order. The weights make 0.1 deg of residual error or 0.2 V of control
chatter cost as much as 1 deg s of IAE.

Grids (the other options stay at their class defaults, in particular random initial
weights for ckf-nnpid and nnpid-ac, as in the paper, and Jia's rule with the guard for
nnpid-ac):

* ``nnpid``: eta_out x eta_hidden x jacobian;
* ``ckf-nnpid``: kappa x r x q x kd_projection;
* ``nnpid-ac``: kappa x horizon x q x kd_projection.

``nnpid-ac-stroud`` is not tuned: it is nnpid-ac's set with ``rule="stroud53"`` (an
ablation of the rule only); the script reports its score with that set.

Usage::

    python scripts/tune_learning_controllers.py [--jobs 2] [--only nnpid-ac] [--write]
    python scripts/tune_learning_controllers.py --record-only --write

``--write`` regenerates ``nnpid_cosim/controllers/settings.py`` with the winners (run
``ruff format`` on it afterwards);
``--record-only`` re-evaluates the stored sets (after a change of the code that should not
change the choice) and refreshes the record.
Run time: about 15-30 min on 2 cores.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pprint
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from nnpid_cosim.controllers import CONTROLLERS, settings
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters, ArmPlant

TUNING_SEEDS = (0, 1, 2, 3, 4)
T_END = 5.0
H = 1e-3

GRIDS: dict[str, dict[str, list]] = {
    "nnpid": {
        "eta_out": [1e-2, 1e-1, 1.0, 10.0, 100.0],
        "eta_hidden": [0.0, 1e-2, 1e-1],
        "jacobian": ["fixed", "estimated"],
    },
    "ckf-nnpid": {
        "kappa": [5.0, 25.0, 100.0],
        "r": [10.0, 100.0, 1000.0],
        "q": [0.0, 1e-6],
        "kd_projection": [False, True],
    },
    "nnpid-ac": {
        "kappa": [2.0, 5.0, 10.0, 25.0],
        "horizon": [10.0, 25.0, 50.0],
        "q": [0.0, 1e-6, 1e-4],
        "kd_projection": [False, True],
    },
}

_PLANT: ArmPlant | None = None


def _plant() -> ArmPlant:
    global _PLANT
    if _PLANT is None:
        _PLANT = ArmPlant(ArmParameters(payload=0.0), scheme="radau5", h=H)
    return _PLANT


def simulate_no_load(controller, t_end: float = T_END) -> tuple[np.ndarray, np.ndarray]:
    """Run the no-load benchmark; return q (n+1, 4) rad and u (n, 4) V."""
    plant = _plant()
    x = plant.initial_state(Q0_HANGING)
    controller.initialize(0.0)
    n = int(round(t_end / H))
    q = np.empty((n + 1, 4))
    u = np.empty((n, 4))
    q[0] = x[:4]
    tau = np.zeros(4)
    for k in range(n):
        u[k] = controller.step_control(Q_REF, x[:4])
        x = plant.step(x, u[k], tau)
        q[k + 1] = x[:4]
        if not np.all(np.isfinite(x)):
            q[k + 1 :] = np.nan
            break
    return q, u


def run_metrics(name: str, kwargs: dict, seed: int) -> dict:
    """Metrics of one no-load run of controller ``name`` with settings ``kwargs``."""
    cls = CONTROLLERS[name.replace("-stroud", "")][0]
    ctrl = cls(seed=seed, **kwargs)
    q, u = simulate_no_load(ctrl)
    err = np.degrees(Q_REF - q)
    finite = bool(np.all(np.isfinite(err)))
    tail = slice(-int(0.5 / H), None)
    return {
        "seed": seed,
        "finite": finite,
        "final_deg": np.abs(err[-1]).tolist(),
        "iae": (np.abs(err[1:]).sum(axis=0) * H).tolist(),
        "tail": np.abs(err[tail]).max(axis=0).tolist(),
        "chatter": u[tail].std(axis=0).tolist(),
    }


def score(runs: list[dict]) -> float:
    """The objective of the module docstring (inf if infeasible)."""
    worst = 0.0
    for m in runs:
        if not m["finite"] or max(m["final_deg"]) > 1.0:
            return float("inf")
        s = sum(m["iae"]) + 10.0 * sum(m["tail"]) + 5.0 * sum(m["chatter"])
        worst = max(worst, s)
    return worst


def _job(args):
    name, kwargs, seed = args
    return name, json.dumps(kwargs, sort_keys=True), run_metrics(name, kwargs, seed)


def tune(name: str, jobs: int) -> tuple[dict, float, list[dict], list]:
    grid = GRIDS[name]
    keys = list(grid)
    values = itertools.product(*(grid[k] for k in keys))
    configs = [dict(zip(keys, vals, strict=True)) for vals in values]
    tasks = [(name, c, s) for c in configs for s in TUNING_SEEDS]
    results: dict[str, list[dict]] = {}
    with Pool(jobs) as pool:
        for _, key, m in pool.imap_unordered(_job, tasks):
            results.setdefault(key, []).append(m)
    table = []
    for c in configs:
        key = json.dumps(c, sort_keys=True)
        runs = sorted(results[key], key=lambda m: m["seed"])
        table.append((score(runs), c, runs))
    best = min(table, key=lambda row: row[0])  # min keeps the first of equal scores
    return best[1], best[0], best[2], table


def pid_tuned_gains() -> dict:
    """SIMC gains per joint on the linear joint models (see settings.PID_TUNED_GAINS)."""
    from nnpid_cosim.controllers.pid import simc_pid_gains
    from nnpid_cosim.plants.linear import joint_transfer_function

    gains = {"kp": [], "ki": [], "kd": []}
    for j in range(1, 5):
        tf = joint_transfer_function(ArmParameters(), j, include_inductance=False)
        num, den = tf.num[0][0], tf.den[0][0]  # num / (a s^2 + b s)
        kp, ki, kd = simc_pid_gains(num[-1] / den[1], den[0] / den[1], settings.PID_TUNED_TAU_C)
        gains["kp"].append(float(kp))
        gains["ki"].append(float(ki))
        gains["kd"].append(float(kd))
    return gains


def _summary(runs: list[dict]) -> dict:
    return {
        "worst_final_error_deg": round(max(max(m["final_deg"]) for m in runs), 4),
        "worst_chatter_V": round(max(max(m["chatter"]) for m in runs), 4),
        "max_total_iae_deg_s": round(max(sum(m["iae"]) for m in runs), 4),
    }


def write_settings(chosen: dict, record: dict, gains: dict) -> Path:
    path = Path(settings.__file__)
    text = path.read_text()
    head = text[: text.index("#: SIMC closed-loop time constant")]
    body = (
        "#: SIMC closed-loop time constant of ``pid-tuned`` (s)\n"
        f"PID_TUNED_TAU_C = {settings.PID_TUNED_TAU_C!r}\n\n"
        "#: per-joint gains of ``pid-tuned``: Kp (V/rad), Ki (V/(rad s)), Kd (V s/rad)\n"
        f"PID_TUNED_GAINS = {pprint.pformat({k: tuple(v) for k, v in gains.items()}, width=96)}"
        "\n\n#: hyperparameters per learning controller (keyword arguments of its class)\n"
        f"LEARNING_SETTINGS: dict[str, dict] = {pprint.pformat(chosen, width=96)}\n\n"
        "#: what the tuning script saw for the chosen settings (no-load, seeds 0-4)\n"
        f"TUNING_RECORD: dict[str, dict] = {pprint.pformat(record, width=96)}\n"
    )
    path.write_text(head + body)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--only", choices=sorted(GRIDS), action="append", help="tune only this")
    parser.add_argument("--write", action="store_true", help="regenerate settings.py")
    parser.add_argument(
        "--record-only",
        action="store_true",
        help="do not tune: re-evaluate the stored settings and refresh TUNING_RECORD",
    )
    args = parser.parse_args(argv)
    names = [] if args.record_only else (args.only or list(GRIDS))
    chosen = {k: dict(v) for k, v in settings.LEARNING_SETTINGS.items()}
    record = {k: dict(v) for k, v in settings.TUNING_RECORD.items()}
    for name in names:
        t0 = time.perf_counter()
        best, best_score, runs, table = tune(name, args.jobs)
        print(f"\n== {name}: {len(table)} configurations x {len(TUNING_SEEDS)} seeds "
              f"in {time.perf_counter() - t0:.0f} s")  # fmt: skip
        for sc, c, rr in sorted(table, key=lambda row: row[0]):
            worst = max(max(m["final_deg"]) for m in rr)
            print(f"  score {sc:9.3f}  worst |e(5 s)| {worst:8.3f} deg  {c}")
        print(f"-> {name}: {best} (score {best_score:.3f})")
        chosen[name] = best
        record[name] = {"score": round(best_score, 4), **_summary(runs)}
    if args.record_only:
        for name in GRIDS:
            runs = [run_metrics(name, chosen[name], seed) for seed in TUNING_SEEDS]
            record[name] = {"score": round(score(runs), 4), **_summary(runs)}
            print(f"{name} with its stored set {chosen[name]}: {record[name]}")
    # the ablation row: nnpid-ac's set with the positive rule
    stroud = {**chosen["nnpid-ac"], "rule": "stroud53"}
    runs = [run_metrics("nnpid-ac-stroud", stroud, s) for s in TUNING_SEEDS]
    record["nnpid-ac-stroud"] = {"score": round(score(runs), 4), **_summary(runs)}
    print(f"nnpid-ac-stroud with nnpid-ac's set: {record['nnpid-ac-stroud']}")
    gains = pid_tuned_gains()
    print(f"pid-tuned SIMC gains (tau_c = {settings.PID_TUNED_TAU_C} s): {gains}")
    if args.write:
        print(f"wrote {write_settings(chosen, record, gains)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
