"""The learners' diagnostics: the critic's part of the innovation, ``critic_share`` and
``negative_kp_time_s``, per law output, per run, and the same in every run mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.analysis.registry import controller_diagnostic_rows
from nnpid_cosim.controllers import NNPIDAC
from nnpid_cosim.experiments.scenarios import run_scenario
from nnpid_cosim.experiments.tasks import run_rows
from nnpid_cosim.plants import Q0_HANGING, Q_REF


@pytest.mark.parametrize("innovation", ["signed", "value", "signed-sqrt"])
def test_the_critic_free_part_of_the_innovation_is_its_h0_value(innovation: str) -> None:
    ctrl = NNPIDAC(seed=4, innovation=innovation, kappa=3.0, gamma=0.7)
    y = Q0_HANGING.copy()
    for _ in range(5):
        y = y + 0.01 * (Q_REF - y)
        ctrl.step_control(Q_REF, y)
    e = Q_REF - y  # the error of the last sample (rad)
    d = ctrl.diagnostics
    nu = np.array([d[f"nu[{j}]"] for j in range(1, 5)])
    part = np.array([d[f"nu_critic[{j}]"] for j in range(1, 5)])
    sign = np.sign(ctrl.sensitivity_settings.g0)
    own = {
        "signed": 3.0 * sign * e,
        "value": 3.0 * 1.7 * 0.5 * e**2,
        "signed-sqrt": 3.0 * sign * e * math.sqrt(1.7),
    }[innovation]
    np.testing.assert_allclose(nu - part, own, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(nu, ctrl.state["nu"], rtol=0, atol=0)


def test_a_vanishing_lookahead_leaves_the_critic_no_share() -> None:
    shares = {}
    for horizon in (1e-3, 30.0):
        run = run_scenario("no-load", "nnpid-ac", seed=100, t_end=0.3,
                           controller_options={"horizon": horizon})  # fmt: skip
        shares[horizon] = [r["critic_share"] for r in run_rows(run)]
    assert all(s < 0.01 for s in shares[1e-3])  # H = 0.001: the innovation is kappa s e
    assert all(s > 0.05 for s in shares[30.0])


def test_diagnostic_rows_by_hand() -> None:
    t = np.arange(5) * 1e-3
    nu = np.array([[3.0, 1.0], [0.0, 1.0], [4.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    part = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    kp = np.array([[-1.0, 2.0], [-1.0, 2.0], [1.0, 2.0], [-0.5, 2.0], [1.0, 2.0]])
    signals = {"controller.nu": nu, "controller.nu_critic": part, "controller.kp": kp}
    rows = controller_diagnostic_rows(t, signals, n_joints=2)
    assert rows[0]["critic_share"] == pytest.approx(5.0 / 5.0)  # sqrt(25) / sqrt(9 + 16)
    assert rows[1]["critic_share"] == 0.0
    assert rows[0]["negative_kp_time_s"] == pytest.approx(3e-3)
    assert rows[1]["negative_kp_time_s"] == 0.0
    # a controller that logs no innovation (CKF-NNPID, the PIDs): NaN share
    only_kp = controller_diagnostic_rows(t, {"controller.kp": kp}, n_joints=2)
    assert math.isnan(only_kp[0]["critic_share"])
    assert all(math.isnan(v) for v in controller_diagnostic_rows(t, None, 2)[0].values())


def test_run_columns_per_controller_and_run_mode() -> None:
    pid = run_rows(run_scenario("no-load", "pid", seed=100, t_end=0.1))
    assert all(math.isnan(r["critic_share"]) for r in pid)
    assert all(r["negative_kp_time_s"] == 0.0 for r in pid)  # fixed positive gains
    ckf = run_rows(run_scenario("no-load", "ckf-nnpid", seed=100, t_end=0.1))
    assert all(math.isnan(r["critic_share"]) for r in ckf)
    assert all(0.0 <= r["negative_kp_time_s"] <= 0.1 + 1e-9 for r in ckf)
    normal = run_rows(run_scenario("no-load", "nnpid-ac", seed=100, t_end=0.1))
    fast = run_rows(run_scenario("no-load", "nnpid-ac", seed=100, t_end=0.1,
                                 mode="accelerated"))  # fmt: skip
    for a, b in zip(normal, fast, strict=True):
        assert a["critic_share"] == pytest.approx(b["critic_share"], rel=1e-9)
        assert a["negative_kp_time_s"] == b["negative_kp_time_s"]
