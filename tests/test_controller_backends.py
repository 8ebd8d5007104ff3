"""The compiled control laws in closed loop and at their branches, the guard at its boundary,
NaN handling, and behavioural checks of NNPID-AC and CKF-NNPID that do not use the code.

* closed loops: for every registered controller the compiled block and the numpy oracle
  (``tests/reference``; for the MIMO baselines, which have none, the law in CasADi's virtual
  machine), each against the nonlinear arm, agree to 1e-9 rad in q over 5 s on ``no-load``
  and ``max-load``, seeds 100 and 101 (plain loops of ``plant.step`` and ``step_control``:
  the master adds nothing to compare and costs time);
* one step at each branch from constructed states: the guard firing, failed downdates, the
  first samples, saturation and anti-windup;
* NaN in, NaN out (the generated ``fmin``/``fmax`` would swallow it);
* the guard at its boundary (numpy and compiled alike);
* the package's two backends ("compiled", "casadi") give NaN for NaN and survive a copy;
* the effective Kd stays >= 0 under the projection, and the critic's successor-error
  prediction recomputed by hand in the test equals the controller's.
"""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from reference import make_reference, reference_class

from nnpid_cosim.constants import STEP
from nnpid_cosim.controllers import (
    CONTROLLERS,
    NNPIDAC,
    PID,
    ArmController,
    has_control_law,
    make_controller,
)
from nnpid_cosim.controllers.laws.symbolic import guard_scalar as guard_scalar_sx
from nnpid_cosim.estimation import cubature_rule
from nnpid_cosim.estimation.guard import (
    DEFAULT_GUARD_EPS,
    guard_pzz,
    guard_scalar,
    resolve_guard_eps,
)
from nnpid_cosim.experiments.scenarios import get_scenario
from nnpid_cosim.plants import Q_REF, ArmParameters, ArmPlant
from nnpid_cosim.plants.compiled import CompiledFunction

#: the controllers with a CasADi law (every registered one); the per-joint ones (not the
#: MIMO baselines) have the regressor state
NAMES = [n for n in CONTROLLERS if has_control_law(n)]
JOINT_NAMES = [n for n in NAMES if not issubclass(CONTROLLERS[n][0], ArmController)]
STEPS = round(5.0 / STEP)


def _reference(name: str, seed: int):
    """The numpy oracle of ``name``; a MIMO baseline (no oracle) in CasADi's virtual machine."""
    if name in JOINT_NAMES:
        return make_reference(name, seed=seed)
    return make_controller(name, seed=seed, backend="casadi")


def _built(name: str, backend: str, **settings):
    """``make_controller`` with a package backend, or the numpy oracle (``"reference"``)."""
    if backend == "reference":
        return make_reference(name, **settings)
    return make_controller(name, backend=backend, **settings)


@pytest.fixture(scope="module")
def plants():
    return {
        name: ArmPlant(ArmParameters(payload=get_scenario(name).payload), h=STEP)
        for name in ("no-load", "max-load")
    }


def closed_loop(ctrl, plant, q0, steps=STEPS, record=None):
    """q (steps+1, 4) of ``ctrl`` against the arm; ``record(ctrl)`` is called every sample."""
    x = plant.initial_state(q0)
    q = np.empty((steps + 1, 4))
    q[0] = x[:4]
    zero = np.zeros(4)
    for k in range(steps):
        u = ctrl.step_control(Q_REF, x[:4])
        if record is not None:
            record(ctrl)
        x = plant.step(x, u, zero)
        q[k + 1] = x[:4]
    return q


# ---------------------------------------------------------------------------------------
# compiled against numpy in closed loop
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["no-load", "max-load"])
@pytest.mark.parametrize("name", NAMES)
def test_compiled_and_numpy_closed_loops_agree(name, scenario, plants):
    q0 = np.array(get_scenario(scenario).q0)
    for seed in (100, 101):
        compiled = make_controller(name, seed=seed)
        assert compiled.backend == "compiled"
        q_c = closed_loop(compiled, plants[scenario], q0)
        q_n = closed_loop(_reference(name, seed), plants[scenario], q0)
        diff = np.abs(q_c - q_n).max()
        if diff > 1e-9:
            # a loop that amplifies rounding (a learner with a large filter gain) may drift
            # further: bound it by what a 1e-15 rad change of the start does to the reference
            nudged = closed_loop(_reference(name, seed), plants[scenario], q0 + 1e-15)
            sensitivity = np.abs(nudged - q_n).max()
            assert diff <= max(1e-9, 10 * sensitivity), f"{name} {scenario} seed {seed}"
        assert np.ptp(q_c, axis=0).min() > 0.05  # every joint moved (rad)


# ---------------------------------------------------------------------------------------
# one step at each branch
# ---------------------------------------------------------------------------------------


def _one_step(ctrl_c, ctrl_n, state, r, y):
    ctrl_c.state = state
    ctrl_n.state = state
    return ctrl_c.step_control(r, y), ctrl_n.step_control(r, y)


def _random_filter_state(ctrl, rng, s_scale, r_value):
    state = {k: np.array(v) for k, v in ctrl.initial_state().items()}
    state["w"] = rng.standard_normal((4, 6)) * 2.0
    low = np.tril(rng.standard_normal((4, 6, 6))) * s_scale
    idx = np.arange(6)
    low[:, idx, idx] = np.abs(low[:, idx, idx]) + 0.1 * s_scale
    state["S"] = low
    state["R"] = np.full(4, r_value)
    state["started"] = np.ones(1)
    state["n_samples"] = np.full(1, 10.0)
    state["k"] = np.full(1, 1e9)  # R_k = 0.99 R_{k-1} + 0.01 nu^2 stays tiny
    state["e_prev"] = rng.uniform(-0.5, 0.5, 4)
    state["u1"] = rng.uniform(-5, 5, 4)
    return state


@pytest.mark.parametrize(("options", "counter"), [
    ({"r_min": 0.0, "kappa": 1e-3}, "guard_events"),
    ({"r_min": 0.0, "kappa": 1e-3, "guard_eps": None}, "downdate_failures"),
])  # fmt: skip
def test_guard_and_failed_downdate_branches_agree(options, counter):
    """Random states with a tiny R (and a tiny innovation, so that R stays tiny): the jia5
    rule's signed weights make C = P_uu - B small or negative, so the guard fires (or,
    without it, downdates fail)."""
    rng = np.random.default_rng(11)
    ctrl_c = NNPIDAC(seed=0, q=0.0, **options)
    ctrl_n = reference_class(NNPIDAC)(seed=0, q=0.0, **options)
    events = 0
    for _ in range(150):
        state = _random_filter_state(ctrl_n, rng, 10.0 ** rng.uniform(-1, 1), 1e-9)
        y = Q_REF + rng.uniform(-1.0, 1.0, 4)
        u_c, u_n = _one_step(ctrl_c, ctrl_n, state, Q_REF, y)
        np.testing.assert_allclose(u_c, u_n, rtol=0, atol=1e-9)
        fired = ctrl_n.state[counter] - state[counter]
        assert np.array_equal(ctrl_c.state[counter] - state[counter], fired)
        for key in ("w", "S"):
            scale = 1.0 + np.abs(ctrl_n.state[key]).max()
            np.testing.assert_allclose(ctrl_c.state[key], ctrl_n.state[key], atol=1e-9 * scale)
        assert np.all(np.isfinite(ctrl_c.state["S"]))  # a failed downdate leaks no NaN
        events += int(fired.sum())
        if counter == "downdate_failures":
            failed = fired > 0
            assert np.array_equal(ctrl_c.state["S"][failed], state["S"][failed])  # prior kept
            assert np.array_equal(ctrl_c.state["w"][failed], state["w"][failed])
    assert events >= 10, f"only {events} {counter} in 600 joint-steps: the branch was not hit"


@pytest.mark.parametrize("name", JOINT_NAMES)
def test_first_sample_has_no_derivative_kick_and_matches(name):
    ctrl_c = make_controller(name, seed=100)
    ctrl_n = make_reference(name, seed=100)
    y0 = Q_REF - np.array([0.3, -0.2, 0.1, 0.05])
    for k in range(3):  # the first samples: started = 0, then the sensitivity's n < 2
        y = y0 + 1e-3 * k
        np.testing.assert_allclose(
            ctrl_c.step_control(Q_REF, y), ctrl_n.step_control(Q_REF, y), rtol=0, atol=1e-12
        )
        if k == 0:
            assert np.array_equal(ctrl_c.state["d"], np.zeros(4))  # bumpless start
    pid = PID(kp=2.0, ki=3.0, kd=7.0)
    e = Q_REF - y0
    np.testing.assert_allclose(pid.step_control(Q_REF, y0), 2.0 * e + 3.0 * STEP * e, atol=1e-15)


def test_saturation_and_anti_windup_branches():
    ctrl_c, ctrl_n = PID(), reference_class(PID)()
    y = Q_REF - np.array([1.0, -1.0, 0.5, -0.5])  # 25 V/rad x 0.5 rad: saturated
    for _ in range(50):
        u_c, u_n = ctrl_c.step_control(Q_REF, y), ctrl_n.step_control(Q_REF, y)
        assert np.array_equal(u_c, np.array([5.0, -5.0, 5.0, -5.0]))
        assert np.array_equal(u_c, u_n)
    # conditional integration: only the first sample integrated
    np.testing.assert_allclose(ctrl_c.state["z"], STEP * (Q_REF - y), rtol=0, atol=1e-15)
    free = PID(anti_windup=False)
    for _ in range(50):
        free.step_control(Q_REF, y)
    np.testing.assert_allclose(free.state["z"], 50 * STEP * (Q_REF - y), rtol=1e-12)


# ---------------------------------------------------------------------------------------
# NaN in, NaN out
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["compiled", "casadi"])
@pytest.mark.parametrize("name", NAMES)
def test_nan_measurement_gives_nan_command(name, backend):
    ctrl = make_controller(name, seed=100, backend=backend)
    for _ in range(5):
        ctrl.step_control(Q_REF, Q_REF - 0.1)
    y = Q_REF - 0.1
    y[1] = np.nan
    u = ctrl.outputs(0.0, {"r": Q_REF, "y": y})["u"]
    assert np.isnan(u[1]), f"{name}/{backend}: a NaN measurement gave u = {u[1]} V"
    if name.startswith("pid"):
        assert np.all(np.isfinite(u[[0, 2, 3]]))  # the other joints are independent


# ---------------------------------------------------------------------------------------
# the guard at its boundary (issue #16 item 1)
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compiled_guard():
    pzz, b, r, eps = (ca.SX.sym(n) for n in ("pzz", "b", "r", "eps"))
    out, fired = guard_scalar_sx(pzz, b, r, eps)
    return CompiledFunction(ca.Function("guard_scalar", [pzz, b, r, eps], [out, fired]))


def test_guard_boundary_numpy_and_compiled(compiled_guard):
    eps = DEFAULT_GUARD_EPS
    # C / Pzz = 0.07 > eps: no firing, P_zz unchanged
    for b, fires in ((0.93, False), (0.97, True)):
        new, fired = guard_scalar(np.array([1.0]), np.array([b]), np.array([0.1]), eps)
        new_c, fired_c = compiled_guard(1.0, b, 0.1, eps)
        new3, fired3 = guard_pzz(np.ones((1, 1, 1)), np.full((1, 1, 1), b), np.ones((1, 1, 1)), eps)
        assert bool(fired[0]) is fires and bool(fired_c[0]) is fires and bool(fired3[0]) is fires
        expected = b / (1.0 - 0.05) if fires else 1.0
        assert new[0] == expected and new_c[0] == expected and new3[0, 0, 0] == expected
    assert 0.97 / 0.95 == pytest.approx(1.0210526315789474, abs=0)


def test_guard_auto_resolves_to_005_for_signed_weights():
    _, w_jia = cubature_rule("jia5", 6)
    assert w_jia.min() < 0
    assert resolve_guard_eps("auto", w_jia) == 0.05
    assert resolve_guard_eps("auto", cubature_rule("ckf3", 6)[1]) is None
    assert resolve_guard_eps("auto", cubature_rule("stroud53", 6)[1]) is None
    law = make_controller("nnpid-ac").law
    assert {p.name: p.value for p in law.parameters}["guard_eps"] == 0.05


# ---------------------------------------------------------------------------------------
# behaviour, independent of the implementation (issue #16 item 4)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["nnpid-ac", "ckf-nnpid"])
def test_projection_keeps_the_effective_kd_nonnegative_under_max_load(name, plants):
    ctrl = make_controller(name, seed=100)
    assert ctrl.kd_projection
    kd_min = []

    def record(c):
        w = c.state["w"]
        # effective Kd = u_max w2_D phi'(0) w1_D / c_D, from the weights themselves
        kd = c.u_max * w[:, 5] * w[:, 2] * c.actor.slope0 / c.actor.scales[2]
        kd_min.append(kd.min())
        assert kd.min() == pytest.approx(min(c.diagnostics[f"kd[{j}]"] for j in range(1, 5)))

    closed_loop(ctrl, plants["max-load"], np.array(get_scenario("max-load").q0), record=record)
    assert min(kd_min) >= 0.0
    # without the projection the learning does drive Kd negative (the test can fail)
    free = make_controller(name, seed=100, kd_projection=False)
    neg = []
    closed_loop(
        free, plants["max-load"], np.array(get_scenario("max-load").q0), steps=1000,
        record=lambda c: neg.append((c.state["w"][:, 5] * c.state["w"][:, 2]).min()),
    )  # fmt: skip
    assert min(neg) < 0.0


def _by_hand_critic(ctrl, state, r, y, g):
    """NNPID-AC's critic, written out from the paper's equations with plain loops."""
    e = r - y
    e_prev = state["e_prev"]
    s = np.linalg.cholesky(state["S"] @ np.swapaxes(state["S"], 1, 2) + ctrl.q * np.eye(6))
    xi, wts = cubature_rule(ctrl.rule, 6)
    z = np.clip(state["z"] + STEP * e, -1.0, 1.0)
    w, v_prev = state["w"], state["v_prev"]  # conditional integration while saturated
    hold = (np.abs(v_prev) > ctrl.u_max) & (w[:, 1] * w[:, 4] * e * v_prev > 0)
    z = np.where(hold, state["z"], z)
    d = (e - e_prev) / STEP
    c_p, c_i, c_d = ctrl.actor.scales
    horizon = ctrl.horizon
    e_bar, value = np.zeros(4), 0.5 * e**2
    for j in range(4):
        for i in range(len(wts)):
            point = state["w"][j] + s[j] @ xi[i]
            v = 0.0
            for inp, k in ((e[j] / c_p, 0), (z[j] / c_i, 1), (d[j] / c_d, 2)):
                v += point[3 + k] * np.tanh(0.5 * point[k] * inp)
            u_i = min(max(ctrl.u_max * v, -ctrl.u_max), ctrl.u_max)
            # one-step successor error, H samples ahead
            e_hat = e[j] + horizon * ((e[j] - e_prev[j]) - g[j] * (u_i - state["u1"][j]))
            e_bar[j] += wts[i] * e_hat
            value[j] += ctrl.gamma * wts[i] * 0.5 * e_hat**2
    return e_bar, value


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_critic_successor_error_prediction_by_hand(backend, plants):
    ctrl = _built("nnpid-ac", backend, seed=100, horizon=10.0)
    assert ctrl.horizon == 10.0 and ctrl.innovation == "signed"
    closed_loop(ctrl, plants["no-load"], np.array(get_scenario("no-load").q0), steps=300)
    state = {k: np.array(v) for k, v in ctrl.state.items()}
    y = Q_REF - np.array([0.02, -0.03, 0.01, 0.04])
    ctrl.step_control(Q_REF, y)
    g = ctrl.state["g"]  # the sensitivity estimate of this sample (tested elsewhere)
    e_bar, value = _by_hand_critic(ctrl, state, Q_REF, y, g)
    np.testing.assert_allclose(ctrl.state["nu"], ctrl.kappa * e_bar, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ctrl.state["value"], value, rtol=1e-9, atol=1e-15)


# ---------------------------------------------------------------------------------------
# backends: the virtual-machine fallback, per-instance buffers
# ---------------------------------------------------------------------------------------


def test_without_a_compiler_the_law_runs_in_casadis_virtual_machine(monkeypatch):
    import nnpid_cosim.controllers.laws as laws
    from nnpid_cosim.plants import compiled as compiled_module

    def no_compiler():
        raise compiled_module.CompilerNotFoundError("no C compiler found (test)")

    monkeypatch.setattr(compiled_module, "_compiler", no_compiler)
    monkeypatch.setattr(laws, "_COMPILED", {})
    monkeypatch.setenv("NNPID_COSIM_CACHE", str(Path_tmp()))  # nothing cached there
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        vm = PID(kp=3.0)
    assert vm._runner.library_path is None
    ref = reference_class(PID)(kp=3.0)
    for k in range(20):
        y = Q_REF - 0.1 * np.cos(0.1 * k)
        np.testing.assert_allclose(vm.step_control(Q_REF, y), ref.step_control(Q_REF, y),
                                   rtol=0, atol=1e-12)  # fmt: skip


def Path_tmp():  # noqa: N802 - a fresh, empty folder
    import tempfile

    return tempfile.mkdtemp(prefix="nnpid-cosim-empty-cache-")


def test_instances_have_their_own_buffers():
    """Two compiled instances stepped alternately equal each run alone (no shared state)."""
    a, b = make_controller("nnpid-ac", seed=100), make_controller("nnpid-ac", seed=101)
    alone = make_controller("nnpid-ac", seed=100)
    for k in range(50):
        y = Q_REF - 0.2 + 1e-3 * k
        ua = a.step_control(Q_REF, y)
        b.step_control(Q_REF, y + 0.05)
        assert np.array_equal(ua, alone.step_control(Q_REF, y))
    assert not np.array_equal(a.state["w"], b.state["w"])


def test_bad_inputs_are_refused_with_the_port_named():
    ctrl = make_controller("nnpid-ac", seed=0)
    with pytest.raises(ValueError, match="input y must have 4 entries"):
        ctrl.outputs(0.0, {"r": Q_REF, "y": np.zeros(3)})
    with pytest.raises(ValueError, match="input r must have 4 entries"):
        ctrl.outputs(0.0, {"r": 0.5, "y": Q_REF})
    with pytest.raises(ValueError, match="unknown backend 'fortran'; accepted: 'compiled'"):
        make_controller("pid", backend="fortran")


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_ckf_nnpid_weight_update_by_hand(backend, plants):
    """CKF-NNPID's update from the covariance definitions (no square-root algebra):
    w+ = w + P_wu / P_uu * kappa s e_k, then the Kd projection."""
    ctrl = _built("ckf-nnpid", backend, seed=100)
    assert ctrl.rule == "ckf3" and ctrl.inner_iterations == 1 and ctrl.eta_bp == 0.0
    closed_loop(ctrl, plants["no-load"], np.array(get_scenario("no-load").q0), steps=300)
    state = {k: np.array(v) for k, v in ctrl.state.items()}
    y = Q_REF - np.array([0.02, -0.03, 0.01, 0.04])
    ctrl.step_control(Q_REF, y)
    e = Q_REF - y
    z = np.clip(state["z"] + STEP * e, -1.0, 1.0)
    w, v_prev = state["w"], state["v_prev"]
    hold = (np.abs(v_prev) > ctrl.u_max) & (w[:, 1] * w[:, 4] * e * v_prev > 0)
    z = np.where(hold, state["z"], z)
    inputs = np.stack([e / 1.0, z / 1.0, (e - state["e_prev"]) / STEP / 5.0], axis=1)
    xi, wts = cubature_rule("ckf3", 6)
    expected = np.empty((4, 6))
    for j in range(4):
        cov = state["S"][j] @ state["S"][j].T + ctrl.q * np.eye(6)  # P^- = P + q I
        root = np.linalg.cholesky(cov)
        points = [w[j] + root @ p for p in xi]
        raw = [sum(x[3 + k] * np.tanh(0.5 * x[k] * inputs[j, k]) for k in range(3)) for x in points]
        u_pts = np.clip(ctrl.u_max * np.array(raw), -ctrl.u_max, ctrl.u_max)
        u_hat = wts @ u_pts
        p_uu = wts @ (u_pts - u_hat) ** 2 + ctrl.r
        p_wu = sum(wts[i] * (points[i] - w[j]) * (u_pts[i] - u_hat) for i in range(len(wts)))
        expected[j] = w[j] + p_wu / p_uu * (ctrl.kappa * 1.0 * e[j])
        if expected[j, 2] * expected[j, 5] < 0:  # the Kd >= 0 projection
            expected[j, 2] = 0.0
    np.testing.assert_allclose(ctrl.state["w"], expected, rtol=1e-9, atol=1e-12)
    assert not np.allclose(expected, w)  # the update did something


@pytest.mark.parametrize("backend", ["compiled", "casadi"])
def test_a_copy_continues_where_the_original_is(backend):
    import copy
    import pickle

    ctrl = make_controller("nnpid-ac", seed=100, backend=backend)
    for k in range(20):
        ctrl.step_control(Q_REF, Q_REF - 0.3 + 1e-3 * k)
    twins = [copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))]
    y = Q_REF - 0.25
    u = ctrl.step_control(Q_REF, y)
    for twin in twins:
        assert twin.backend == backend
        assert np.array_equal(twin.step_control(Q_REF, y), u)
        assert np.array_equal(twin.pack_state(), ctrl.pack_state())


_FP_TRAP_SCRIPT = r"""
import ctypes, ctypes.util, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_controller_backends import _random_filter_state
from nnpid_cosim.controllers import CONTROLLERS, NNPIDAC, has_control_law, make_controller
from nnpid_cosim.plants import Q0_HANGING, Q_REF

libm = ctypes.CDLL(ctypes.util.find_library("m"))
TRAPS = 0x01 | 0x04 | 0x08  # FE_INVALID | FE_DIVBYZERO | FE_OVERFLOW (x86 glibc)

def trapped(ctrl, r, y):
    ctrl._r_in[:] = r
    ctrl._y_in[:] = y
    libm.feenableexcept(TRAPS)
    ctrl._evaluate()
    libm.fedisableexcept(TRAPS)
    ctrl._x_in[:] = ctrl._x_out

path = Q0_HANGING + np.linspace(0, 1, 300)[:, None] * (Q_REF - Q0_HANGING)
for name in CONTROLLERS:
    if not has_control_law(name):
        continue
    ctrl = make_controller(name, seed=100)
    for y in path:
        trapped(ctrl, Q_REF, y)
rng = np.random.default_rng(11)
for options in ({"r_min": 0.0, "kappa": 1e-3}, {"r_min": 0.0, "kappa": 1e-3, "guard_eps": None}):
    ctrl = NNPIDAC(seed=0, q=0.0, **options)
    for _ in range(100):
        ctrl.state = _random_filter_state(ctrl, rng, 10.0 ** rng.uniform(-1, 1), 1e-9)
        trapped(ctrl, Q_REF, Q_REF + rng.uniform(-1.0, 1.0, 4))
print("no floating-point exception")
"""


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "AMD64"),
    reason="feenableexcept with x86 flag values (glibc)",
)
def test_compiled_laws_raise_no_floating_point_exception():
    """Both branches of an if_else are evaluated: no sqrt of a negative number, no division
    by zero, no overflow, even where a downdate fails or the guard fires (traps on, so a
    violation kills the subprocess with SIGFPE)."""
    here = str(Path(__file__).parent)
    done = subprocess.run(
        [sys.executable, "-c", _FP_TRAP_SCRIPT, here], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"exit {done.returncode}: {done.stderr[-2000:]}"
    assert "no floating-point exception" in done.stdout
