"""The planted bugs of ``scripts/mutation.py``: one :class:`Mutant` per plausible mistake.

Each is a textual edit ``(file, exact old text, new text, tests, what)``: the old text must
occur exactly once in its file (else the mutant is stale), and the tests are the files or
pytest node ids that should catch it. ``mutation.py`` plants them one at a time in a copy of
the repository and runs the tests; ``docs/mutation.md`` lists the results.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MUTANTS", "Mutant"]


@dataclass(frozen=True)
class Mutant:
    """One planted bug: replace ``old`` (exactly once in ``file``) by ``new``."""

    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


_ALGEBRA = "nnpid_cosim/estimation/algebra.py"
_GUARD = "nnpid_cosim/estimation/guard.py"
_SYMBOLIC = "nnpid_cosim/controllers/laws/symbolic.py"
_LEARNING_LAWS = "nnpid_cosim/controllers/laws/learning_laws.py"
_ARCHIVE = "nnpid_cosim/blocks/fmu/archive.py"
_TUNER = "nnpid_cosim/experiments/tuning/tuner.py"
_LAWS_TESTS = "tests/test_control_laws.py"
_ACC_TESTS = "tests/test_accelerated.py"
_FMI3_TESTS = "tests/test_fmi3_export.py"
_IMPORT_TESTS = "tests/test_fmu_import.py"
_TUNING_TESTS = "tests/test_tuning.py"
_CTRL_TESTS = (
    "tests/test_controllers.py",
    "tests/test_controller_backends.py",
    "tests/test_control_laws.py",
)

MUTANTS: tuple[Mutant, ...] = (
    # --- analysis -------------------------------------------------------------------------
    Mutant("band-5pct", "analysis/metrics.py", "band: float = 0.02,", "band: float = 0.05,",
           ("tests/test_metrics.py",), "settling band 2 % -> 5 %"),
    Mutant("rise-limits", "analysis/metrics.py", "rise_limits: tuple[float, float] = (0.1, 0.9)",
           "rise_limits: tuple[float, float] = (0.05, 0.9)",
           ("tests/test_metrics.py",), "rise time from 5 % instead of 10 %"),
    Mutant("ss-window", "analysis/metrics.py", "ss_window: float = 0.5,",
           "ss_window: float = 0.25,", ("tests/test_metrics.py",),
           "steady-state window 0.5 s -> 0.25 s"),
    Mutant("table-median", "analysis/tables.py",
           "median = math.inf if math.isinf(b) else float(0.5 * (a + b))",
           "median = math.inf if math.isinf(b) else float(b)",
           ("tests/test_tables_figures.py",), "even-count median takes the upper middle value"),
    Mutant("nlp-voltage-bound", "analysis/physical_limit.py",
           "opti.set_value(problem.u_max, u_max)", "opti.set_value(problem.u_max, 0.98 * u_max)",
           ("tests/test_physical_limit.py",), "minimum-time NLP's voltage bound 5 V -> 4.9 V"),
    Mutant("nlp-collocation", "analysis/physical_limit.py",
           'nodes = np.append(0.0, ca.collocation_points(degree, "radau"))',
           'nodes = np.append(0.0, ca.collocation_points(degree, "legendre"))',
           ("tests/test_physical_limit.py",), "Legendre nodes in the Radau transcription"),
    Mutant("resample-floor", "analysis/physical_limit.py",
           "n_steps = max(1, math.ceil(duration / h - 1e-9))",
           "n_steps = max(1, math.floor(duration / h))",
           ("tests/test_physical_limit.py",), "resampled command one step short"),
    Mutant("discrete-pid", "analysis/classical.py",
           "return kp + ki * ts * z / (z - 1) + kd * (z - 1) / (ts * z)",
           "return kp + ki * ts / (z - 1) + kd * (z - 1) / (ts * z)",
           ("tests/test_classical.py",), "integrator of the classical PID delayed one sample"),
    # --- estimation (numpy: the generic filter, which the tests' oracles use) -------------
    Mutant("cubature-weight-sign", "nnpid_cosim/estimation/cubature.py",
           "w1 = (4.0 - n) / (2.0 * (n + 2.0) ** 2)", "w1 = (n - 4.0) / (2.0 * (n + 2.0) ** 2)",
           ("tests/test_cubature.py", "tests/test_srckf.py"), "jia5 axis weight's sign"),
    Mutant("cubature-pair-weight", "nnpid_cosim/estimation/cubature.py",
           "w2 = 1.0 / (n + 2.0) ** 2", "w2 = 1.0 / (n + 2.0) ** 2 / 2.0",
           ("tests/test_cubature.py", "tests/test_srckf.py"), "jia5 pair weight halved"),
    Mutant("downdate-sign", _ALGEBRA, "return _rank1_modify(s, v, -1.0)",
           "return _rank1_modify(s, v, 1.0)", ("tests/test_srckf.py",),
           "chol_downdate performs an update"),
    Mutant("scalar-downdate-sign", "nnpid_cosim/estimation/updates.py",
           "s_new, ok = rank1_apply(s, a * (1.0 / np.sqrt(pzz))[:, None], -1.0)",
           "s_new, ok = rank1_apply(s, a * (1.0 / np.sqrt(pzz))[:, None], 1.0)",
           ("tests/test_srckf.py", *_CTRL_TESTS),
           "scalar measurement update's downdate becomes an update"),
    Mutant("tria-sign", _ALGEBRA,
           "sign = np.where(np.diagonal(s, axis1=-2, axis2=-1) < 0.0, -1.0, 1.0)",
           "sign = np.ones(s.shape[:-1])", ("tests/test_srckf.py",),
           "tria no longer makes the diagonal positive"),
    Mutant("beta-min", _ALGEBRA, "BETA_MIN = 1e-12", "BETA_MIN = -1.0",
           ("tests/test_srckf.py", *_CTRL_TESTS),
           "a downdate that loses definiteness is accepted (numpy and compiled)"),
    Mutant("guard-eps", _GUARD, "DEFAULT_GUARD_EPS = 0.05", "DEFAULT_GUARD_EPS = 0.1",
           ("tests/test_srckf.py", *_CTRL_TESTS), "guard margin 0.05 -> 0.1"),
    Mutant("guard-inflation", _GUARD, "inflated = b / (1.0 - eps) + np.where(",
           "inflated = b / (1.0 - 0.5 * eps) + np.where(", ("tests/test_srckf.py", *_CTRL_TESTS),
           "the numpy guard inflates Pzz to B / (1 - eps/2)"),
    Mutant("guard-threshold", _GUARD, "fired = pzz - b <= eps * pzz",
           "fired = pzz - b <= 0.5 * eps * pzz", ("tests/test_srckf.py", *_CTRL_TESTS),
           "the numpy guard fires at half its margin"),
    # --- controllers (the CasADi laws: the compiled default backend) -----------------------
    Mutant("guard-inflation-compiled", _SYMBOLIC, "inflated = b / (1.0 - eps) + ca.if_else(",
           "inflated = b / (1.0 - 0.5 * eps) + ca.if_else(", _CTRL_TESTS,
           "the compiled guard inflates Pzz to B / (1 - eps/2)"),
    Mutant("downdate-check-compiled", _SYMBOLIC, "ok = 1.0 - acc > BETA_MIN",
           "ok = 1.0 + acc > BETA_MIN", _CTRL_TESTS,
           "the compiled downdate never counts as failed"),
    Mutant("kd-projection", "nnpid_cosim/controllers/laws/common.py",
           "w[2] = ca.if_else(w[2] * w[5] < 0.0, 0.0, w[2])",
           "w[2] = ca.if_else(w[2] * w[5] > 0.0, 0.0, w[2])", _CTRL_TESTS,
           "Kd projection zeroes the wrong weights"),
    Mutant("critic-horizon", _LEARNING_LAWS,
           'e_bar = e + horizon * (de - g * (stats["u_hat"] - state["u1"]))',
           'e_bar = e + (horizon - 1.0) * (de - g * (stats["u_hat"] - state["u1"]))',
           _CTRL_TESTS, "critic predicts the successor error with horizon H - 1"),
    Mutant("adaptive-r-gain", _LEARNING_LAWS, "d_k = ca.fmax(1.0 / k, 1.0 - p[",
           "d_k = ca.fmax(1.0 / (k + 1.0), 1.0 - p[", _CTRL_TESTS,
           "adaptive R's averaging weight 1/(k+1)"),
    Mutant("activation", _SYMBOLIC, 'if name == "bipolar":\n        return ca.tanh(0.5 * pre)',
           'if name == "bipolar":\n        return ca.tanh(pre)', _CTRL_TESTS,
           "bipolar sigmoid without the factor 1/2"),
    Mutant("integrator-clamp", "nnpid_cosim/controllers/laws/common.py",
           'z_new = clip(z_prev + p["ts"] * e, -p["z_max"], p["z_max"])',
           'z_new = clip(z_prev + p["ts"] * e, -p["z_max"], 2.0 * p["z_max"])', _CTRL_TESTS,
           "integral memory clamped at 2 z_max above"),
    Mutant("anti-windup", "nnpid_cosim/controllers/laws/common.py",
           "ki_sign * e * v_prev > 0.0)", "ki_sign * e * v_prev < 0.0)", _CTRL_TESTS,
           "conditional integration freezes the wrong direction"),
    # --- the learned critic (critic="td"): its CasADi law ----------------------------------
    Mutant("td-error-sign", _LEARNING_LAWS,
           'delta = ca.if_else(learn, target - _sum_products(theta, phi), 0.0)',
           'delta = ca.if_else(learn, _sum_products(theta, phi) - target, 0.0)',
           ("tests/test_td_critic.py",), "TD error with the wrong sign"),
    Mutant("td-unnormalised", _LEARNING_LAWS,
           "norm = 1.0 + _sum_products(phi, phi)", "norm = 1.0",
           ("tests/test_td_critic.py",), "plain instead of normalised TD(0) step"),
    Mutant("td-greedy-sign", _LEARNING_LAWS,
           "u_star = clip(-b / (2.0 * ca.if_else(valid, a, 1.0)), -1.0, 1.0)",
           "u_star = clip(b / (2.0 * ca.if_else(valid, a, 1.0)), -1.0, 1.0)",
           ("tests/test_td_critic.py",), "the critic's maximiser instead of its minimiser"),
    Mutant("td-law-spread", _LEARNING_LAWS,
           "expected = _sum_products(theta, phi_mean) + theta[2] * stats[\"spread\"] / "
           "(u_max * u_max)",
           "expected = _sum_products(theta, phi_mean)",
           ("tests/test_td_critic.py",), "compiled law: expected value without the points' spread"),
    Mutant("td-warmup", _LEARNING_LAWS,
           'active = ca.logic_and(valid, state["n_samples"] >= p["critic_warmup"])',
           'active = ca.logic_and(valid, state["n_samples"] > p["critic_warmup"])',
           ("tests/test_td_critic.py",), "warm-up one sample longer"),
    # --- plant ----------------------------------------------------------------------------
    Mutant("rotor-inertia", "plants/parameters.py", "rotor_inertia: float = 1.0e-6",
           "rotor_inertia: float = 2.0e-6", ("tests/test_plant.py",),
           "rotor inertia doubled"),
    Mutant("gravity", "plants/parameters.py", '"gravity",\n        9.81,',
           '"gravity",\n        9.80,', ("tests/test_plant.py",), "g = 9.80 m/s^2"),
    Mutant("radau-coefficient", "plants/stepping.py",
           "[(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9],",
           "[(16 - _S6) / 36, (16 + _S6) / 36, 1 / 8],", ("tests/test_plant.py",),
           "Radau IIA Butcher matrix entry a33"),
    Mutant("radau-a12", "plants/stepping.py", "(296 - 169 * _S6) / 1800,",
           "(296 - 168 * _S6) / 1800,", ("tests/test_plant.py",),
           "Radau IIA Butcher matrix entry a12 off by 0.0014"),
    # --- blocks, scenarios, FMU import -----------------------------------------------------
    Mutant("event-time", "nnpid_cosim/blocks/_util.py",
           "return t >= t_event - TIME_TOLERANCE * max(1.0, abs(t_event))",
           "return t > t_event + TIME_TOLERANCE * max(1.0, abs(t_event))",
           ("tests/test_blocks.py",), "an event placed on a sample fires one sample late"),
    Mutant("disturbance-duration", "nnpid_cosim/experiments/scenario_records.py",
           "duration: float = 0.05", "duration: float = 0.04",
           ("tests/test_reproduce.py", "tests/test_diagram_file.py", "tests/test_sweep.py"),
           "disturbance pulse 50 ms -> 40 ms"),
    Mutant("zip-slip", _ARCHIVE, 'if ".." in name.split("/"):',
           'if ".." in name.split("\\\\"):', ("tests/test_hostile_fmu.py",),
           "'..' members of an FMU archive accepted"),
    Mutant("zip-symlink", _ARCHIVE,
           "if stat.S_ISLNK(info.external_attr >> 16):",
           "if stat.S_ISLNK(info.external_attr >> 17):", ("tests/test_hostile_fmu.py",),
           "symbolic links in an FMU archive accepted"),
    # --- evaluation statistics -------------------------------------------------------------
    Mutant("recovery-band", "analysis/tracking.py", "RECOVERY_BAND: float = 0.02",
           "RECOVERY_BAND: float = 0.05", ("tests/test_tracking.py",),
           "recovery band 2 % -> 5 % of the amplitude"),
    Mutant("holm-step-down", "analysis/paired.py",
           "stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])",
           "stepped = (m - np.arange(m)) * p[order]", ("tests/test_statistics.py",),
           "Holm without the running maximum"),
    Mutant("bootstrap-level", "analysis/paired.py",
           "lo_k = max(1, math.ceil(n_resamples * alpha / 2.0 - 1e-9))",
           "lo_k = max(1, math.ceil(n_resamples * alpha - 1e-9))", ("tests/test_statistics.py",),
           "lower bootstrap bound at the 5 % point"),
    Mutant("one-sided-test", "analysis/paired.py", 'signed_rank_pvalue(d, "two-sided")',
           'signed_rank_pvalue(d, "less")', ("tests/test_statistics.py",),
           "one-sided signed-rank test"),
    Mutant("verdict-direction", "analysis/paired.py",
           'return "better" if lower == lower_is_better else "worse"',
           'return "worse" if lower == lower_is_better else "better"',
           ("tests/test_statistics.py",), "better and worse swapped"),
    # --- sweep ------------------------------------------------------------------------------
    Mutant("resume", "nnpid_cosim/experiments/sweep/campaign.py",
           "todo = [c for c in configs if c.run_id not in done]", "todo = list(configs)",
           ("tests/test_sweep.py",), "resume reruns every run"),
    Mutant("atomic-write", "nnpid_cosim/experiments/sweep/store.py",
           'tmp = folder / (name + ".tmp")',
           "tmp = folder / name", ("tests/test_sweep.py",),
           "part file written under its final name (no temporary name and rename)"),
    # --- issue 27: the code added since the last round (its own module's tests) ------------
    Mutant("pid-law-cache", "nnpid_cosim/controllers/laws/pid_law.py",
           'key = ("pid", rs.anti_windup, rs.derivative)', 'key = ("pid", rs.anti_windup)',
           (f"{_LAWS_TESTS}::test_a_pid_law_is_chosen_by_its_derivative_as_well_as_its_anti_windup",),
           "PID laws cached without their derivative form"),
    Mutant("accelerated-watch-cache", "nnpid_cosim/diagram/fused_loop.py",
           "f.table_width, f.update is not None, i in watched,",
           "f.table_width, f.update is not None,",
           (f"{_ACC_TESTS}::test_a_watch_on_a_structure_first_run_unwatched_still_stops_the_accelerated_run",),
           "accelerated loops cached without which blocks are watched"),
    Mutant("matrix-gain-order", "nnpid_cosim/blocks/signal.py",
           'K.ravel(order="F"), matrix_outputs)', "K.ravel(), matrix_outputs)",
           (f"{_ACC_TESTS}::test_a_non_symmetric_matrix_gain_gives_the_same_output_in_both_modes_bit_for_bit",),
           "accelerated matrix Gain reads K row by row into a column-major matrix"),
    Mutant("fmi3-dependency-union", "fmus/xml3.py",
           "merged = None if previous is None or deps is None else [*previous, *deps]",
           "merged = previous",
           (f"{_FMI3_TESTS}::test_an_array_outputs_dependencies_are_the_union_over_its_members",),
           "an FMI 3 array unknown keeps its first member's dependencies only"),
    Mutant("refused-step-diagnostics", "fmus/c/controller_model.c",
           "memcpy(&s->d.real[M_VR_U], outputs, (M_N_U + M_N_DIAG) * sizeof(double));",
           "memcpy(&s->d.real[M_VR_U], outputs, M_N_U * sizeof(double));",
           ("tests/test_controller_fmu.py::"
            "test_a_step_refused_for_diverged_weights_leaves_the_last_accepted_outputs",),
           "a refused controller DoStep restores u but not the diagnostics"),
    Mutant("fmi3-get-vr-bound", "fmus/c/fmi3_glue.c",
           "if (vr[k] >= (fmi3ValueReference)M3_N_VARIABLES\n            || (M3_TYPE",
           "if (vr[k] > (fmi3ValueReference)M3_N_VARIABLES\n            || (M3_TYPE",
           (f"{_FMI3_TESTS}::test_a_value_reference_equal_to_the_number_of_variables_is_refused",),
           "fmi3GetFloat64 accepts vr = the number of variables (reads past the tables)"),
    Mutant("fmi3-set-vr-bound", "fmus/c/fmi3_glue.c",
           "if (vr[k] >= (fmi3ValueReference)M3_N_VARIABLES) {",
           "if (vr[k] > (fmi3ValueReference)M3_N_VARIABLES) {",
           (f"{_FMI3_TESTS}::test_a_value_reference_equal_to_the_number_of_variables_is_refused",),
           "fmi3SetFloat64 (and the other setters) accept vr = the number of variables"),
    Mutant("me-time-event-in-step", "nnpid_cosim/blocks/fmu/modelexchange.py",
           "if self.next_time is not None and self.next_time < t_end:\n"
           "                target = self.next_time",
           "if self.next_time is not None and self.next_time < t_end:\n"
           "                target = t_end",
           (f"{_IMPORT_TESTS}::test_a_time_event_inside_a_model_exchange_step_is_handled_at_its_time",),
           "Model Exchange integrates past a time event to the end of the step"),
    Mutant("fmi3-start-time", "nnpid_cosim/blocks/fmu/instance.py",
           'self.call("fmi3EnterInitializationMode", t0, tol is not None, tol or 0.0, t0, False,',
           'self.call("fmi3EnterInitializationMode", t0, tol is not None, tol or 0.0, 0.0, False,',
           (f"{_IMPORT_TESTS}::test_an_fmi3_fmu_starts_at_the_diagrams_t0",),
           "FMI 3 startTime 0 whatever the diagram's t0"),
    Mutant("wilcoxon-zsplit", "analysis/signed_rank.py",
           'float(stats.wilcoxon(d, zero_method="wilcox", alternative=alternative).pvalue)',
           'float(stats.wilcoxon(d, zero_method="zsplit", alternative=alternative).pvalue)',
           ("tests/test_statistics.py",), "tied pairs split between the signs, not dropped"),
    Mutant("holm-family", "analysis/comparisons.py",
           'family: Sequence[str] = ("scenario", "metric"),',
           'family: Sequence[str] = ("scenario",),',
           ("tests/test_statistics.py",), "Holm over the whole scenario, not scenario x metric"),
    Mutant("fisher-one-sided", "analysis/claims.py",
           "p = float(stats.fisher_exact([[k, n - k], [kb, nb - kb]]).pvalue)",
           'p = float(stats.fisher_exact([[k, n - k], [kb, nb - kb]], alternative="greater")'
           ".pvalue)",
           ("tests/test_claims.py",), "the stability claim's Fisher test one-sided"),
    Mutant("diverged-is-stable", "analysis/claims.py",
           'return not bool(row["diverged"]) and math.isfinite(value)',
           "return math.isfinite(value)",
           ("tests/test_claims.py",),
           "a diverged run with a finite settling time counts as stable"),
    Mutant("subsystem-watches", "nnpid_cosim/diagram/subsystem.py",
           'checks.update({f"{name}.{k}": list(v) for k, v in iw.items()})', "checks.update({})",
           ("tests/test_subsystem.py",), "a subsystem's inner watches are dropped when flattened"),
    Mutant("ssp-feedthrough", "nnpid_cosim/diagram/ssp_import.py",
           'settings.setdefault(comp.get("name"), {})[k] = v == "true"',
           'settings.setdefault(comp.get("name"), {})[k] = v == "1"',
           ("tests/test_ssp.py::"
            "test_a_feedthrough_flag_is_kept_and_a_loop_through_it_refused_as_algebraic",),
           "from_ssp reads direct_feedthrough=\"true\" as False"),
    Mutant("to-toml-class-defaults", "nnpid_cosim/files/diagram_toml.py",
           'which a file cannot say")\n        params[k] = default\n',
           'which a file cannot say")\n', ("tests/test_diagram_toml.py",),
           "a controller built from its class is written without its class defaults"),
    Mutant("tune-resume-tasks", _TUNER, '"tasks": [t.name for t in tasks], "t_end": t_end,',
           '"t_end": t_end,',
           (f"{_TUNING_TESTS}::test_resuming_a_study_made_with_other_tasks_is_refused_naming_both_task_lists",),
           "a study's tasks are not part of the settings a resume must match"),
    Mutant("widen-past-limit", _TUNER, '"new": min(new, hard_high)})', '"new": new})',
           (f"{_TUNING_TESTS}::test_a_bound_widened_past_its_hard_limit_is_clipped_at_the_limit",),
           "a bound widened past its hard limit is not clipped"),
)  # fmt: skip
