"""The CasADi control laws against the numpy reference controllers, option by option.

Every option that selects a different law (rule, activation, innovation, integral form,
derivative, projection, guard, sensitivity mode, critic, Jacobian mode, inner iterations,
gradient fusion) is stepped along the same measurement path by the compiled law and by the numpy
oracle (``tests/reference``), both from the oracle's state at every sample: commands and
states must agree to round-off. No timing here (see ``benchmarks/bench_controllers.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import make_reference, reference_class

from nnpid_cosim.controllers import (
    NNPIDAC,
    PAPER_LITERAL,
    PID,
    GradientNNPID,
    HybridCKFNNPID,
    controller_law,
)
from nnpid_cosim.controllers.sensitivity import SensitivitySettings
from nnpid_cosim.experiments.ablations import VARIANTS
from nnpid_cosim.plants import Q0_HANGING, Q_REF

STEPS = 400


def _path(steps: int = STEPS) -> np.ndarray:
    rng = np.random.default_rng(1)
    path = Q0_HANGING + np.linspace(0, 1, steps)[:, None] ** 0.5 * (Q_REF - Q0_HANGING)
    return path + 5e-5 * np.cumsum(rng.standard_normal(path.shape), axis=0)


CASES = [
    (PID, {}),
    (PID, {"anti_windup": False, "derivative": "measurement", "derivative_filter": 0.01}),
    (PID, {"kp": [30.0, 20.0, 10.0, 5.0], "ki": 100.0, "kd": 0.2, "z_max": 0.01}),
    (NNPIDAC, {}),
    (NNPIDAC, {"kappa": 5.0, "kd_projection": True, "q": 1e-4}),
    (NNPIDAC, {"rule": "stroud53", "kd_projection": True, "q": 1e-4}),
    (NNPIDAC, {"rule": "ckf3"}),
    (NNPIDAC, {**PAPER_LITERAL, "kappa": 1.0}),
    (NNPIDAC, {"innovation": "signed-sqrt", "activation": "satlin"}),
    (NNPIDAC, {"integral": "recurrence", "derivative": "measurement", "derivative_filter": 0.01}),
    (NNPIDAC, {"q": 0.0, "r_fading": None, "r_min": 0.0, "guard_eps": None}),
    (NNPIDAC, {"init": "pid", "sensitivity": SensitivitySettings(mode="fixed")}),
    (NNPIDAC, {"guard_eps": 0.2, "kappa": 200.0, "r0": 1e-6, "r_min": 1e-8}),
    (NNPIDAC, {"critic": "td", "gamma": 0.99}),
    (NNPIDAC, VARIANTS["nnpid-ac-td"].options),  # the registered learned critic (q ~ 1)
    (
        NNPIDAC,
        {
            "critic": "td",
            "gamma": 0.9,
            "critic_warmup": 0,
            "critic_control_weight": 0.1,
            "init": "pid",
            "kd_projection": True,
            "rule": "ckf3",
        },
    ),
    (
        NNPIDAC,
        {
            "critic": "td",
            "gamma": 0.5,
            "critic_rate": 1.5,
            "integral": "recurrence",
            "derivative": "measurement",
            "derivative_filter": 0.01,
        },
    ),
    (NNPIDAC, VARIANTS["nnpid-ac-hdp"].options),  # the HDP reading, every 20 ms
    (
        NNPIDAC,
        {
            "critic": "hdp",
            "gamma": 0.8,
            "critic_control_weight": 0.05,
            "critic_period": 0.015,
            "critic_warmup": 0,
            "q": 1e-4,
            "derivative": "measurement",
            "derivative_filter": 0.01,
        },
    ),
    (HybridCKFNNPID, {}),
    (HybridCKFNNPID, {"kappa": 100.0, "kd_projection": True, "r": 100.0}),
    (HybridCKFNNPID, {"rule": "stroud53", "q": 0.0, "activation": "logistic"}),
    (HybridCKFNNPID, {"inner_iterations": 3, "eta_bp": 0.5}),
    (HybridCKFNNPID, {"rule": "jia5", "anti_windup": False}),
    (GradientNNPID, {}),
    (GradientNNPID, {"eta_out": 10.0, "eta_hidden": 0.0}),
    (GradientNNPID, {"jacobian": "estimated", "kd_projection": True}),
    (GradientNNPID, {"activation": "bipolar", "init": "random"}),
]


@pytest.mark.parametrize(("cls", "options"), CASES)
def test_compiled_law_equals_the_numpy_reference(cls, options):
    _assert_compiled_equals_reference(cls, options)


def test_a_pid_law_is_chosen_by_its_derivative_as_well_as_its_anti_windup():
    # built in this order in one process: the measurement law must not be the cached error
    # law of the same anti-windup (the reference step at sample 200 tells them apart: a
    # derivative on the error kicks, one on the measurement does not)
    for derivative in ("error", "measurement"):
        _assert_compiled_equals_reference(PID, {"anti_windup": True, "derivative": derivative})
    error, measurement = (PID(derivative=d).law.function for d in ("error", "measurement"))
    assert error.name() != measurement.name()


def _assert_compiled_equals_reference(cls, options):
    """Step the compiled law and the numpy reference from the reference's state each sample."""
    compiled = cls(seed=3, **options)
    reference = reference_class(cls)(seed=3, **options)
    assert compiled.backend == "compiled" and compiled.law.function.n_in() == 4
    assert np.array_equal(compiled.pack_state(), reference.pack_state())
    for k, y in enumerate(_path()):
        r = Q_REF if k < STEPS // 2 else Q_REF + 0.3
        compiled.state = reference.state  # one step from the same state
        u = compiled.step_control(r, y)
        u_ref = reference.step_control(r, y)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9, err_msg=f"u at step {k}")
        for key, val in reference.state.items():
            np.testing.assert_allclose(
                compiled.state[key], val, rtol=1e-8, atol=1e-10, err_msg=f"{key} at step {k}"
            )
        diag, diag_ref = compiled.diagnostics, reference.diagnostics
        assert list(diag) == list(diag_ref) == list(compiled.law.diagnostics)
        assert np.array_equal(compiled.diagnostics_array, list(diag.values()))
        np.testing.assert_allclose(
            list(diag.values()), list(diag_ref.values()), rtol=1e-8, atol=1e-9
        )


@pytest.mark.parametrize("name", ["pid", "nnpid-ac"])
def test_controller_law_contract(name):
    law = controller_law(name, seed=100)
    f = law.function
    assert [f.name_in(i) for i in range(4)] == ["x", "r", "y", "p"]
    assert [f.name_out(i) for i in range(3)] == ["x_next", "u", "diag"]
    assert f.size1_in(0) == law.initial_state.size == sum(s.size for s in law.states)
    assert f.size1_in(3) == len(law.parameters) and f.size1_out(2) == len(law.diagnostics)
    assert law.sample_period == 1e-3
    # x0 holds the weights of make_controller(name, seed)
    ctrl = make_reference(name, seed=100)
    assert np.array_equal(law.initial_state, ctrl.pack_state())
    # one step of the bare function equals the reference block
    x1, u, diag = f(law.initial_state, Q_REF, Q0_HANGING, law.parameter_values)
    u_ref = ctrl.step_control(Q_REF, Q0_HANGING)
    np.testing.assert_allclose(u.full().ravel(), u_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x1.full().ravel(), ctrl.pack_state(), rtol=0, atol=1e-12)
    assert law.diagnostics[:4] == ("kp[1]", "kp[2]", "kp[3]", "kp[4]")


@pytest.mark.parametrize("name", ["pid", "pid-tuned", "nnpid", "ckf-nnpid", "nnpid-ac",
                                  "nnpid-ac-stroud"])  # fmt: skip
def test_law_parameters_have_units_ranges_and_checked_changes(name):
    law = controller_law(name, seed=100)
    names = [q.name for q in law.parameters]
    assert len(set(names)) == len(names)
    for q in law.parameters:
        assert q.unit and q.description and q.accepts(q.value), q
    assert ("guard_eps" in names) == (name == "nnpid-ac")  # jia5 has signed weights
    with pytest.raises(ValueError, match="has no parameter 'kapa'; accepted: "):
        law.parameter_vector(kapa=1.0)
    with pytest.raises(ValueError, match=r"u_max = 0.0 is outside \(0, inf\) V"):
        law.parameter_vector(u_max=0.0)
    if name == "pid":  # a changed entry of p acts as the same setting of the block
        p = law.parameter_vector(**{"kp[2]": 3.0})
        ctrl = make_reference(name, kp=[25.0, 3.0, 25.0, 25.0])
        u = law.function(law.initial_state, Q_REF, Q0_HANGING, p)[1].full().ravel()
        np.testing.assert_allclose(u, ctrl.step_control(Q_REF, Q0_HANGING), atol=1e-12)
        assert u[1] != law.function(law.initial_state, Q_REF, Q0_HANGING,
                                    law.parameter_values)[1].full().ravel()[1]  # fmt: skip
