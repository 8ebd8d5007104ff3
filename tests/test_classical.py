"""Classical analysis: margins on a frequency grid against python-control, PID loops."""

from __future__ import annotations

import control
import numpy as np
import pytest

from nnpid_cosim.analysis.classical import (
    analyze_plant,
    discrete_pid,
    gain_margin_text,
    loop_margins,
)
from nnpid_cosim.commands.analyze import analyze_loops, distinct_plants, pid_gains
from nnpid_cosim.plants import ArmParameters
from nnpid_cosim.plants.linear import joint_state_space


def test_discrete_pid_is_the_difference_equation():
    kp, ki, kd, ts = 25.0, 1.5, -1.0, 1e-3
    pid = discrete_pid(kp, ki, kd, ts)
    e = np.sin(np.arange(50) * 0.3)
    u_tf = control.forced_response(pid, T=np.arange(50) * ts, U=e).outputs
    integral = ts * np.cumsum(e)
    derivative = np.diff(e, prepend=0.0) / ts
    assert np.allclose(u_tf, kp * e + ki * integral + kd * derivative, atol=1e-9)


def _exact_margins(loop, ts):
    """Independent reference: crossings found by root-finding (brentq) on the exact response."""
    from scipy.optimize import brentq

    def response(w):
        return complex(np.asarray(loop(np.exp(1j * w * ts))).reshape(-1)[0])

    w_lo, w_hi = 1e-2, 0.999 * np.pi / ts
    wc = brentq(lambda w: abs(response(w)) - 1.0, w_lo, w_hi, xtol=1e-12)
    pm = np.degrees(np.angle(response(wc))) + 180.0
    grid = np.logspace(-2, np.log10(w_hi), 200)
    imag = np.array([response(w).imag for w in grid])
    k = np.flatnonzero(np.sign(imag[:-1]) != np.sign(imag[1:]))[0]
    w180 = brentq(lambda w: response(w).imag, grid[k], grid[k + 1], xtol=1e-12)
    gm = -20 * np.log10(abs(response(w180)))
    return gm, pm, wc


@pytest.mark.parametrize("gain", [5.0, 20.0, 80.0])
def test_loop_margins_match_exact_root_finding(gain):
    ts = 1e-3
    plant = control.c2d(control.tf([gain], [1, 10, 0]), ts, "zoh")
    loop = control.ss(plant * control.tf([1, -0.5], [1, 0], ts))
    gm, pm, wc = loop_margins(loop, ts)
    gm_ref, pm_ref, wc_ref = _exact_margins(loop, ts)
    assert pm == pytest.approx(pm_ref, abs=0.01)
    assert wc == pytest.approx(wc_ref, rel=1e-3)
    assert gm == pytest.approx(gm_ref, abs=0.01)


def test_paper_pid_on_the_joint_model():
    """Joint 1 alone (DC motor + inertia, L -> 0) with the paper's gains."""
    ts = 1e-3
    joint = joint_state_space(ArmParameters(), joint=1, include_inductance=False)[0, 0]
    loop = control.ss(discrete_pid(25.0, 1.5, -1.0, ts)) * control.c2d(joint, ts, "zoh")
    gm, pm, wc = loop_margins(loop, ts)
    gm_ref, pm_ref, wc_ref = _exact_margins(loop, ts)
    assert pm == pytest.approx(pm_ref, abs=0.01)
    assert wc == pytest.approx(wc_ref, rel=1e-3)
    assert 30 < pm < 60  # the paper's gains, Ts-scaled reading: a stable, modest margin


def test_analysis_of_the_benchmark_loops():
    results, poles = analyze_loops(["no-load", "max-load"])
    assert len(results) == 2 * 2 * 4
    assert all(r.closed_loop_stable for r in results)
    # the hanging arm held at q_ref by a constant voltage is gravity-unstable: positive poles
    assert max(p.real for p in poles["max-load"]) > 0
    # the base joint feels no gravity: one pole at the origin
    assert min(abs(p) for p in poles["no-load"]) < 1e-9
    tuned = [r for r in results if r.controller == "pid-tuned" and r.plant == "no-load"]
    assert all(r.phase_margin_deg > 60 for r in tuned)
    paper = [r for r in results if r.controller == "pid"]
    assert all(r.gains == (25.0, 1.5, -1.0) for r in paper)  # the registry's pid gains


def test_analysis_takes_numbers_and_labels_what_it_was_given():
    gains = np.array([[30.0, 2.0, 0.1]] * 4)
    results, poles = analyze_plant(0.0, np.radians([45, -30, 60, 30]), {"mine": gains},
                                   label="here")  # fmt: skip
    assert {(r.plant, r.controller) for r in results} == {("here", "mine")}
    assert [r.gains for r in results] == [(30.0, 2.0, 0.1)] * 4
    with pytest.raises(ValueError, match="gains of 'bad' must be finite"):
        analyze_plant(0.0, np.zeros(4), {"bad": [1.0, 2.0]})


def test_a_learning_controller_is_refused_not_analysed_as_the_paper_pid():
    for name in ("nnpid-ac", "nnpid", "ckf-nnpid", "nnpid-ac-stroud"):
        with pytest.raises(ValueError, match=f"{name} is not a fixed-gain PID.*accepted: pid, "
                           "pid-tuned"):  # fmt: skip
            analyze_loops(["no-load"], controllers=(name,))
    assert pid_gains("pid-tuned").shape == (4, 3)
    assert not np.allclose(pid_gains("pid-tuned"), pid_gains("pid"))


def test_scenarios_that_share_a_plant_are_analysed_once():
    from nnpid_cosim.experiments.scenarios import SCENARIOS

    plants = distinct_plants(list(SCENARIOS))
    assert sorted(plants.values()) == [["max-load"], ["no-load", "disturbance", "sensor-noise"]]
    results, poles = analyze_loops(controllers=("pid",))
    assert list(poles) == ["no-load, disturbance, sensor-noise", "max-load"]
    assert len(results) == 2 * 4


def test_a_negative_gain_margin_is_marked():
    assert gain_margin_text(float("inf")) == "inf"
    assert gain_margin_text(4.21) == "4.2"
    assert gain_margin_text(-43.8) == "-43.8 (reduction)"


def test_analyze_command_writes_the_table_and_the_bode_plots(tmp_path, capsys):
    from nnpid_cosim.cli import main

    assert main(["analyze", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    text = (tmp_path / "analysis.md").read_text()
    assert text == captured.out.split("written:")[0].rstrip("\n") + "\n"
    rows = [line for line in text.splitlines() if line.startswith("| ") and "| pid" in line]
    assert len(rows) == 2 * 4 * 2  # distinct plant x joint x (pid, pid-tuned)
    assert "UNSTABLE" not in text
    # max-load joint 2 with pid-tuned: |L| > 1 at the phase crossover, marked as such
    (row,) = [r for r in rows if r.startswith("| max-load | 2 | pid-tuned")]
    assert "(reduction)" in row
    assert "analyze: [16/16]" in captured.err  # progress, on stderr
    for name in ("no-load", "max-load"):
        assert (tmp_path / f"bode_{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["analyze", "--out", str(tmp_path), "--controllers", "nnpid-ac"]) == 2
    assert "nnpid-ac is not a fixed-gain PID" in capsys.readouterr().err
