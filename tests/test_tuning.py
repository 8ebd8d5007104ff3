"""The tuner: deterministic, resumable, widening its bounds, never on evaluation seeds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.controllers import CONTROLLERS
from nnpid_cosim.experiments.scenarios import with_overrides
from nnpid_cosim.experiments.tasks import TUNING_TASKS
from nnpid_cosim.experiments.tuning import (
    INFEASIBLE,
    N_STARTUP_TRIALS,
    SEARCH_SPACES,
    Parameter,
    SearchSpace,
    objective_value,
    run_cost,
    task_costs,
    tune,
    widen_bounds,
)
from nnpid_cosim.experiments.tuning.replicates import load_replicates
from nnpid_cosim.experiments.tuning.spaces import setting_space

TINY = [TUNING_TASKS["small-step-tune"], TUNING_TASKS["payload-change-tune"]]


def _params(record):
    return [(t["params"], t["value"]) for t in record["trials"]]


def test_run_cost_against_a_hand_computed_value():
    time = np.arange(0, 1001) * 1e-3  # 1 s at 1 ms
    r = np.zeros((1001, 4))
    q = np.full((1001, 4), -math.radians(2.0))  # e = 2 deg everywhere
    u = np.zeros((1001, 4))
    u[::2] = 0.1  # du = +-0.1 V every sample: rms 0.1 V
    # per joint: IAE 2 deg * 1 s, tail 10 * 2 deg, chatter 5 * 0.1 V
    assert run_cost(time, r, q, u) == pytest.approx(4 * (2.0 + 20.0 + 0.5))
    q[500, 1] = np.nan
    assert run_cost(time, r, q, u) == math.inf


def test_objective_is_the_geometric_mean_of_the_normalised_worst_seeds():
    value, per_task = objective_value(
        {"a": [1.0, 4.0], "b": [2.0, 1.0], "c": [math.inf, 1.0]}, {"a": 2.0, "b": 8.0, "c": 1.0}
    )
    assert per_task == {"a": 2.0, "b": 0.25, "c": INFEASIBLE}
    assert value == pytest.approx((2.0 * 0.25 * INFEASIBLE) ** (1 / 3))


def test_every_learner_gets_the_kd_projection_and_supports_it():
    fixed_gain = ("pid-search", "computed-torque", "lqr-i")  # no weights to project
    for name, space in SEARCH_SPACES.items():
        if name in fixed_gain:
            assert space.fixed == {}
            assert setting_space(name, "paper") is space
            continue
        # the learned-critic ablation fixes its critic as well: the same remedy otherwise
        critic = {"nnpid-ac-td": {"critic": "td"}, "nnpid-ac-hdp": {"critic": "hdp"}}.get(name, {})
        assert space.fixed == {"kd_projection": True, **critic}
        assert space.base in CONTROLLERS
        trial = {"gamma": 0.9} if critic else {}  # a learned critic needs a discount < 1
        if name == "nnpid-ac-hdp":  # and the HDP critic a positive control weight
            trial["critic_control_weight"] = 0.01
        assert CONTROLLERS[space.base][0](seed=0, **space.fixed, **trial).kd_projection is True
        # the paper's setting: the same space without the projection
        paper = setting_space(name, "paper")
        assert paper.parameters == space.parameters
        assert paper.fixed == {"kd_projection": False, **critic}
    assert setting_space("pid-search", "paper") is SEARCH_SPACES["pid-search"]
    with pytest.raises(ValueError, match="unknown setting 'moon'; accepted: paper, projected"):
        setting_space("nnpid-ac", "moon")


@pytest.mark.parametrize("name", ["pid-search", "nnpid"])
def test_unseeded_controllers_do_not_depend_on_the_seed(name):
    space = SEARCH_SPACES[name]
    assert not space.seeded
    kwargs = {p.name: (p.low * p.high) ** 0.5 if isinstance(p, Parameter) else p.choices[0]
              for p in space.parameters}  # fmt: skip
    quiet = with_overrides(TINY[0], noise_sigma_deg=0.0)
    a, b = task_costs(space.base, {**space.fixed, **kwargs}, [quiet], [0, 3], t_end=0.3)[
        "small-step-tune"
    ]
    assert a == b and math.isfinite(a)
    # with the tuning noise the seed draws the noise: the runs differ
    noisy = task_costs(space.base, {**space.fixed, **kwargs}, TINY[:1], [0, 3], t_end=0.3)
    assert TINY[0].noise_sigma_deg > 0 and len(set(noisy["small-step-tune"])) == 2


def test_tuning_is_deterministic_for_a_seed(tmp_path):
    kw = {"seed": 7, "tasks": TINY, "t_end": 0.2, "seeds": [0, 1]}
    first = tune("nnpid-ac", 2, tmp_path / "a", **kw)
    second = tune("nnpid-ac", 2, tmp_path / "b", **kw)
    assert _params(first) == _params(second)
    assert first["n_trials"] == 2 and math.isfinite(first["best_value"])
    other = tune("nnpid-ac", 2, tmp_path / "c", **{**kw, "seed": 8})
    assert _params(other) != _params(first)
    rows = (tmp_path / "a" / "nnpid-ac" / "trials.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith(
        "trial,optuna_trial,value,kappa,horizon,gamma,q,r_min,r_fading,p0,init_std,"
    )


class _Counting:
    """A synthetic objective: smaller for larger kp (its optimum beyond the upper bound)."""

    def __init__(self):
        self.calls = 0

    def __call__(self, params):
        self.calls += 1
        return 1.0 / params["kp"] + 1e-3 * abs(math.log(params["ki"])), {"synthetic": 0.0}


def test_resume_runs_only_the_missing_trials_and_matches_an_uninterrupted_run(tmp_path):
    whole = tune("pid-search", 5, tmp_path / "whole", evaluate=_Counting())
    part = _Counting()
    tune("pid-search", 3, tmp_path / "part", evaluate=part)
    resumed = _Counting()
    record = tune("pid-search", 5, tmp_path / "part", resume=True, evaluate=resumed)
    assert (part.calls, resumed.calls) == (3, 2)
    assert _params(record) == _params(whole)
    again = _Counting()
    tune("pid-search", 5, tmp_path / "part", resume=True, evaluate=again)
    assert again.calls == 0
    with pytest.raises(FileExistsError, match="pass --resume"):
        tune("pid-search", 6, tmp_path / "part", evaluate=_Counting())
    with pytest.raises(ValueError, match="made with other settings"):
        tune("pid-search", 6, tmp_path / "part", resume=True, seed=3, evaluate=_Counting())


def test_an_optimum_on_a_bound_widens_it_and_the_search_goes_on(tmp_path):
    budget = N_STARTUP_TRIALS + 15
    record = tune("pid-search", budget, tmp_path, evaluate=_Counting())
    hits = [h for h in record["bounds_hit"] if h["param"] == "kp" and h["side"] == "high"]
    assert hits and hits[0]["old"] == 200.0 and hits[0]["new"] == 2000.0
    assert hits[0]["after_trial"] >= N_STARTUP_TRIALS - 1
    assert record["bounds_final"]["kp"][1] >= 2000.0
    assert max(t["params"]["kp"] for t in record["trials"]) > 200.0  # searched beyond
    assert record["bounds_initial"]["kp"] == [2.0, 200.0]
    stored = json.loads((tmp_path / "pid-search" / "record.json").read_text())
    assert stored["bounds_hit"] == record["bounds_hit"]


def test_an_evaluation_seed_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"seed\(s\) 100 are evaluation seeds \(100-119\)"):
        tune("pid-search", 1, tmp_path, seeds=[0, 100])
    assert not (tmp_path / "pid-search").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--controller", "lqr", "--budget", "2"],
         "unknown controller 'lqr'; accepted: pid-search, nnpid, ckf-nnpid, nnpid-ac, nnpid-ac-td, "
         "nnpid-ac-hdp, computed-torque, lqr-i, "
         "all"),
        (["--controller", "nnpid", "--budget", "0"], "--budget must be >= 1, got 0"),
        (["--controller", "nnpid", "--budget", "2", "--jobs", "0"], "--jobs must be >= 1, got 0"),
        (["--controller", "nnpid", "--budget", "2", "--seeds", "0,105"],
         "seed(s) 105 are evaluation seeds (100-119)"),
        (["--controller", "nnpid", "--budget", "2", "--seeds", "0,x"],
         "--seeds must be comma-separated integers, got '0,x'"),
        (["--controller", "nnpid", "--budget", "2", "--resume"], "nothing to resume: "),
        (["--controller", "nnpid"], "the following arguments are required: --budget"),
        (["--controller", "nnpid", "--budget", "2", "--replicates", "0"],
         "--replicates must be >= 1, got 0"),
        (["--controller", "all", "--budget", "2", "--register"],
         "--register writes the record of both settings: pass --setting both"),
    ],
)  # fmt: skip
def test_bad_arguments_are_usage_errors(capsys, tmp_path, argv, message):
    try:
        status = main(["tune", *argv, "--out", str(tmp_path)])
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and message in err


def test_resuming_with_other_seeds_is_a_usage_error(capsys, tmp_path):
    tune("pid-search", 1, tmp_path / "projected" / "replicate-0", evaluate=_Counting())
    argv = ["tune", "--controller", "pid-search", "--budget", "2", "--out", str(tmp_path)]
    assert main([*argv, "--resume", "--seeds", "0,1"]) == 2
    err = capsys.readouterr().err
    assert "was made with other settings" in err and "same --seed and --seeds" in err


def test_an_existing_study_needs_resume(capsys, tmp_path):
    folder = tmp_path / "projected" / "replicate-0" / "nnpid"
    folder.mkdir(parents=True)
    (folder / "study.sqlite3").write_bytes(b"")
    assert main(["tune", "--controller", "nnpid", "--budget", "2", "--out", str(tmp_path)]) == 2
    assert "study.sqlite3 exists: pass --resume to continue it" in capsys.readouterr().err


def test_the_registered_settings_are_the_best_trials_of_one_tuning_run():
    from nnpid_cosim.controllers import controller_settings, settings
    from nnpid_cosim.experiments.ablations import VARIANTS
    from nnpid_cosim.experiments.tuning import TUNING_JSON, registered

    assert TUNING_JSON == settings.TUNING_JSON
    records = registered()
    # every controller with a search space is tuned (nmpc has none: its weights are stated)
    assert set(records) == set(SEARCH_SPACES)
    assert "nmpc" not in records and settings.BASELINE_SETTINGS["nmpc"] == {}
    budgets = {r["budget"] for r in records.values()}
    # one protocol: the same tasks, seeds and start-up trials; the registered default of each
    # controller is the replicate (sampler seed) with the best value, so the seeds may differ
    configs = {json.dumps({k: v for k, v in r["config"].items()
                           if k not in ("controller", "sampler_seed")})
               for r in records.values()}  # fmt: skip
    assert len(budgets) == 1 and len(configs) == 1
    replicates = load_replicates(TUNING_JSON)
    for name, r in records.items():
        assert r["n_trials"] == r["budget"] == len(r["trials"])
        assert r["config"]["seeds"] == [0, 1, 2, 3, 4]
        best = min(r["trials"], key=lambda t: t["value"])
        assert (best["number"], best["value"]) == (r["best_trial"], r["best_value"])
        assert r["settings"] == {**SEARCH_SPACES[name].fixed, **best["params"]}
        # the registered default is the projected replicate with the lowest best value
        projected = replicates["projected"][name]
        chosen = min(projected, key=lambda rep: rep.best_value)
        assert (chosen.sampler_seed, chosen.best_value) == (
            r["config"]["sampler_seed"], r["best_value"])  # fmt: skip
        if name in ("nnpid-ac-td", "nnpid-ac-hdp"):  # ablations: variants of nnpid-ac
            assert VARIANTS[name].options == r["settings"] == settings.LEARNING_SETTINGS[name]
            continue
        stored = controller_settings(name)
        if name == "pid-search":
            assert stored == {k: best["params"][k] for k in ("kp", "ki", "kd")}
        elif name in settings.BASELINE_RULE_SETTINGS:  # a baseline: tuned, no projection
            assert stored == r["settings"] == settings.BASELINE_SETTINGS[name]
        else:
            assert stored == r["settings"] and stored["kd_projection"] is True


@pytest.mark.parametrize("name", ["pid-search", "nnpid-ac"])
def test_the_registered_best_value_is_reproduced_by_the_objective(name):
    from nnpid_cosim.experiments.tuning import registered

    record = registered()[name]
    space = SEARCH_SPACES[name]
    tasks = [TUNING_TASKS[n] for n in record["config"]["tasks"]]  # the tasks it was tuned on
    costs = task_costs(space.base, record["settings"], tasks, [0, 1, 2, 3, 4])
    value, _ = objective_value(costs, record["reference_costs"])
    assert value == pytest.approx(record["best_value"], rel=1e-9)


def test_resuming_a_study_made_with_other_tasks_is_refused_naming_both_task_lists(tmp_path):
    made = [TUNING_TASKS["small-step-tune"]]
    asked = [TUNING_TASKS["small-step-tune"], TUNING_TASKS["payload-change-tune"]]
    tune("pid-search", 1, tmp_path, tasks=made, evaluate=_Counting())
    resumed = _Counting()
    with pytest.raises(ValueError, match="made with other settings") as info:
        tune("pid-search", 2, tmp_path, resume=True, tasks=asked, evaluate=resumed)
    message = str(info.value)
    assert f"'tasks': {[t.name for t in made]}" in message
    assert f"'tasks': {[t.name for t in asked]}" in message
    assert resumed.calls == 0  # nothing was run on the other tasks


def test_a_bound_widened_past_its_hard_limit_is_clipped_at_the_limit(tmp_path):
    gamma = Parameter("gamma", 0.99, 0.999, "1", "critic discount", log=False, hard_high=0.9999)
    space = SearchSpace("nnpid-ac", "nnpid-ac", (gamma,))
    # the largest gamma is best: the optimum sits on the upper bound, whose linear widening
    # (0.999 + (0.999 - 0.99) / 2 = 1.0035) lies past the hard limit 0.9999
    [change] = widen_bounds(space, space.bounds(), {"gamma": 0.9989})
    assert (change["side"], change["old"], change["new"]) == ("high", 0.999, 0.9999)

    def evaluate(params):
        return 1.0 - params["gamma"], {"synthetic": 0.0}

    record = tune("nnpid-ac", N_STARTUP_TRIALS + 3, tmp_path, space=space, evaluate=evaluate)
    hits = [h for h in record["bounds_hit"] if h["param"] == "gamma"]
    assert [(h["side"], h["old"], h["new"]) for h in hits] == [("high", 0.999, 0.9999)]
    assert record["bounds_final"]["gamma"] == [0.99, 0.9999]
    assert max(t["params"]["gamma"] for t in record["trials"]) <= 0.9999
