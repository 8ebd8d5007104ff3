"""Classical analysis of the arm around a scenario's target: poles, margins, Bode.

For each scenario the full nonlinear plant is linearised exactly at the reference pose
q_ref, at rest, with the drive command that holds it against the scenario's payload
(:func:`nnpid_cosim.plants.linear.linearize`). The 4x4 channel u (V) -> q (rad)
of the quasi-static (8-state) linearisation (the electrical modes at -2.4e6 1/s vanish
under a 1 ms hold) is discretised with a zero-order hold at the control period Ts and
closed, joint by joint, with a discrete PID in the controllers' form

.. math:: C(z) = K_p + K_i T_s \\frac{z}{z-1} + K_d \\frac{z-1}{T_s z},

which is the z-transform of :math:`u_k = K_p e_k + K_i T_s\\sum_{j\\le k} e_j
+ K_d (e_k - e_{k-1})/T_s` (:mod:`nnpid_cosim.controllers.pid`). The loop gain
L = C G gives the gain and phase margins (``control.stability_margins``) and the closed
loop's stability (its poles inside the unit circle). The analysis ignores the drive's
saturation and the coupling through the other joints' motion: it describes small motions
around the target, not the 5 V-limited step from the hanging pose.

Everything here takes numbers: a plant is its payload (kg) and pose q_ref (rad), a
controller its PID gains; the registry names of the scenarios and controllers are resolved
by the ``analyze`` command (:mod:`nnpid_cosim.commands.analyze`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
from numpy.typing import ArrayLike

from ..constants import N_JOINTS, STEP
from ..plants import ArmParameters
from ..plants.linear import linearize

__all__ = [
    "JointLoopAnalysis",
    "analyze_plant",
    "gain_margin_text",
    "discrete_pid",
    "arm_channels",
    "loop_at_a_time",
    "loop_margins",
    "bode_figure",
    "analysis_markdown",
]


def discrete_pid(kp: float, ki: float, kd: float, ts: float) -> control.TransferFunction:
    """The controllers' discrete PID as a transfer function in z (V per rad), period ``ts`` (s).

    Parameters
    ----------
    kp : float
        Proportional gain (V/rad).
    ki : float
        Integral gain (V/(rad s)).
    kd : float
        Derivative gain (V s/rad).
    ts : float
        Sample period (s), > 0.
    """
    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"ts must be a positive sample period (s), got {ts!r}")
    z = control.tf([1, 0], [1], ts)
    return kp + ki * ts * z / (z - 1) + kd * (z - 1) / (ts * z)


def arm_channels(
    params: ArmParameters, q_op: np.ndarray, ts: float
) -> tuple[control.StateSpace, control.StateSpace]:
    """The 4x4 channel u (V) -> q (rad) of the linearised arm, continuous and ZOH-discretised.

    Parameters
    ----------
    params : ArmParameters
        Plant parameters (payload included).
    q_op : array_like
        Operating pose (rad), at rest, held by the gravity-compensating command.
    ts : float
        Sample period (s).
    """
    # the quasi-static model: the electrical modes (-2.4e6 1/s) are z = exp(-2400) = 0 after
    # the 1 ms hold and only make the discrete model ill-conditioned
    full = linearize(params, np.asarray(q_op, float), model="quasi-static")
    channel = full[0:N_JOINTS, 0:N_JOINTS]  # u -> q
    return channel, control.c2d(channel, ts, "zoh")


@dataclass(frozen=True)
class JointLoopAnalysis:
    """Loop-at-a-time figures of one joint with one PID (the other joints' loops closed).

    Attributes
    ----------
    plant, controller : str
        Labels of the linearised plant (e.g. the scenarios that share it) and of the gains.
    joint : int
        Joint 1..4.
    gain_margin_db : float
        Gain margin (dB) of loop j broken at the plant input; inf when the phase never
        crosses -180 deg. Negative when |L| > 1 at the phase crossover: a gain-reduction
        margin (the loop is stable only above that gain; :func:`gain_margin_text`).
    phase_margin_deg : float
        Phase margin (deg).
    crossover_rad_s : float
        Gain-crossover frequency (rad/s).
    closed_loop_stable : bool
        All poles of the closed loop with all four PIDs strictly inside the unit circle.
    gains : tuple of float
        (Kp V/rad, Ki V/(rad s), Kd V s/rad).
    """

    plant: str
    controller: str
    joint: int
    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    closed_loop_stable: bool
    gains: tuple[float, float, float]


def _per_joint_gains(gains: ArrayLike, label: str) -> np.ndarray:
    """(4, 3) [Kp, Ki, Kd] per joint from (3,) or (4, 3), checked finite."""
    array = np.asarray(gains, dtype=float)
    if array.shape == (3,):
        array = np.broadcast_to(array, (N_JOINTS, 3))
    if array.shape != (N_JOINTS, 3) or not np.all(np.isfinite(array)):
        raise ValueError(
            f"gains of {label!r} must be finite [Kp V/rad, Ki V/(rad s), Kd V s/rad], one "
            f"triple or one per joint ({N_JOINTS} x 3), got shape {np.shape(gains)}"
        )
    return np.array(array)


def _diagonal(pids: list[control.TransferFunction], ts: float) -> control.StateSpace:
    """The block-diagonal 4x4 controller (zero where an entry is None)."""
    blocks = [control.ss(p) if p is not None else control.ss([], [], [], [[0.0]], ts)
              for p in pids]  # fmt: skip
    return control.append(*blocks)


def loop_at_a_time(
    plant_d: control.StateSpace, pids: list[control.TransferFunction], joint: int, ts: float
) -> control.StateSpace:
    """Loop gain of joint ``joint`` broken at its plant input, the other loops closed.

    With the other joints under their PIDs, the plant seen by loop j is
    :math:`T_{jj}` of :math:`T = (I + G K_o)^{-1} G` (``K_o`` = the diagonal controller
    without entry j), and the loop gain is :math:`L_j = C_j T_{jj}`.
    """
    others = [p if k != joint - 1 else None for k, p in enumerate(pids)]
    closed = control.feedback(plant_d, _diagonal(others, ts), sign=-1)
    return control.ss(pids[joint - 1]) * closed[joint - 1, joint - 1]


def loop_margins(
    loop: control.StateSpace, ts: float, points: int = 20000
) -> tuple[float, float, float]:
    """Gain margin (dB), phase margin (deg) and gain crossover (rad/s) of a discrete loop.

    Evaluated on a dense logarithmic grid from 1e-2 rad/s to the Nyquist frequency pi/Ts,
    with the crossings interpolated linearly between grid points:

    - gain crossovers: |L| = 1; the phase margin is 180 deg + arg L there, wrapped to
      (-180, 180], the smallest over all crossovers;
    - phase crossovers: arg L = -180 deg (Im L changes sign with Re L < 0); the gain margin
      is -20 log10 |L| there, the smallest over all crossovers (negative for a
      conditionally stable loop whose gain exceeds 1 at a phase crossover).

    NaN crossover (and infinite margins) when there is no crossing. This avoids the
    polynomial route of ``control.stability_margins``, which near-cancelled slow poles of
    the arm make unreliable.
    """
    omega = np.logspace(-2, math.log10(0.999 * math.pi / ts), points)
    response = np.asarray(loop(np.exp(1j * omega * ts))).reshape(-1)
    magnitude = np.abs(response)
    pm, wc = float("inf"), float("nan")
    above = magnitude >= 1.0
    for k in np.flatnonzero(above[:-1] != above[1:]):
        lm0, lm1 = math.log(magnitude[k]), math.log(magnitude[k + 1])
        frac = lm0 / (lm0 - lm1) if lm1 != lm0 else 0.0
        value = response[k] + frac * (response[k + 1] - response[k])
        margin = (math.degrees(np.angle(value)) + 180.0 + 180.0) % 360.0 - 180.0
        if abs(margin) < abs(pm):
            pm, wc = margin, float(omega[k] + frac * (omega[k + 1] - omega[k]))
    gm = float("inf")
    imag = response.imag
    for k in np.flatnonzero(np.sign(imag[:-1]) * np.sign(imag[1:]) < 0):
        frac = imag[k] / (imag[k] - imag[k + 1])
        value = response[k] + frac * (response[k + 1] - response[k])
        if value.real < 0:
            gm = (
                min(gm, -20 * math.log10(abs(value.real)), key=abs)
                if np.isfinite(gm)
                else (-20 * math.log10(abs(value.real)))
            )
    return gm, pm, wc


def analyze_plant(
    payload: float,
    q_ref: ArrayLike,
    gains: Mapping[str, ArrayLike],
    ts: float = STEP,
    *,
    label: str = "",
    on_loop: Callable[[str, int], None] | None = None,
) -> tuple[list[JointLoopAnalysis], tuple[complex, ...]]:
    """Margins and stability of PID loops around one operating point of the arm.

    Parameters
    ----------
    payload : float
        Tip mass (kg).
    q_ref : array_like, shape (4,)
        Operating pose (rad), at rest, held by the gravity-compensating command.
    gains : mapping of str to array_like
        Controller label -> [Kp V/rad, Ki V/(rad s), Kd V s/rad], one triple for every
        joint or one row per joint (4 x 3).
    ts : float
        Control period (s).
    label : str
        Label of the plant in the results (e.g. the scenarios that share it).
    on_loop : callable, optional
        Called with (controller label, joint) before each loop is analysed (progress).

    Returns
    -------
    (results, poles)
        The per-joint loop figures and the open-loop poles (1/s) of the linearised
        quasi-static arm (its mechanical modes; the four electrical modes of the full model
        sit near -2.4e6 1/s).
    """
    params = ArmParameters(payload=float(payload))
    plant_c, plant_d = arm_channels(params, np.asarray(q_ref, float), ts)
    poles = tuple(complex(v) for v in np.sort_complex(plant_c.poles()))
    results = []
    for controller, value in gains.items():
        k = _per_joint_gains(value, controller)
        pids = [discrete_pid(k[j, 0], k[j, 1], k[j, 2], ts) for j in range(N_JOINTS)]
        full = control.feedback(plant_d, _diagonal(pids, ts), sign=-1)
        stable = bool(np.all(np.abs(full.poles()) < 1.0))
        for joint in range(1, N_JOINTS + 1):
            if on_loop:
                on_loop(controller, joint)
            loop = loop_at_a_time(plant_d, pids, joint, ts)
            gm_db, pm, wcp = loop_margins(loop, ts)
            results.append(
                JointLoopAnalysis(
                    plant=label, controller=controller, joint=joint, gain_margin_db=gm_db,
                    phase_margin_deg=float(pm), crossover_rad_s=float(wcp),
                    closed_loop_stable=stable, gains=tuple(float(g) for g in k[joint - 1]),
                )
            )  # fmt: skip
    return results, poles


def gain_margin_text(gain_margin_db: float) -> str:
    """A gain margin for a table: ``inf``, ``4.2``, or ``-43.8 (reduction)`` when negative.

    A negative gain margin is a gain-reduction margin: at the phase crossover |L| > 1, so the
    loop (around an open-loop unstable plant) stays stable only while its gain is not lowered
    by that many dB.
    """
    if math.isinf(gain_margin_db):
        return "inf"
    if gain_margin_db < 0:
        return f"{gain_margin_db:.1f} (reduction)"
    return f"{gain_margin_db:.1f}"


def _pole_text(poles: tuple[complex, ...]) -> str:
    parts = []
    for p in poles:
        if abs(p.imag) < 1e-9 * max(1.0, abs(p)):
            parts.append(f"{p.real:.4g}")
        elif p.imag > 0:
            parts.append(f"{p.real:.4g}±{p.imag:.4g}j")
    return ", ".join(parts)


def analysis_markdown(
    results: list[JointLoopAnalysis], poles: dict[str, tuple[complex, ...]]
) -> str:
    """The analysis as Markdown: open-loop poles per plant, then one row per loop.

    ``poles`` maps each plant label (that of the results) to its open-loop poles.
    """
    lines = [
        "# Classical analysis at q_ref",
        "",
        "Full arm linearised at the reference pose, at rest, held by the gravity-compensating "
        "command; channel u -> q (4x4), ZOH at Ts = 1 ms, closed by the diagonal discrete PID. "
        "Margins are loop-at-a-time: loop j broken at its plant input, the other three "
        "closed. GM: gain margin; PM: phase margin; wc: gain crossover. Margins are the "
        "smallest over all crossings of a dense frequency grid up to pi/Ts; the arm has "
        "gravity-unstable open-loop modes (the positive poles below), so the closed-loop "
        "column (poles of the loop with all four PIDs) is the authoritative stability test. "
        "A negative GM, marked (reduction), is a gain-reduction margin: |L| > 1 at the -180 deg "
        "crossing, so lowering the loop gain by that many dB destabilises the loop. Scenarios "
        "that differ only in what the linearisation leaves out (a disturbance pulse, "
        "measurement noise) share one plant and one row.",
        "",
        "## Open-loop poles of the linearised arm (mechanical modes, 1/s)",
        "",
        "| plant (scenarios) | poles |",
        "|---|---|",
    ]
    for name, p in poles.items():
        lines.append(f"| {name} | {_pole_text(p)} |")
    lines += [
        "",
        "## PID loops",
        "",
        "| plant (scenarios) | joint | controller | Kp, Ki, Kd | GM (dB) | PM (deg) | wc (rad/s) "
        "| closed loop (all 4) |",
        "|---|---:|---|---|---:|---:|---:|---|",
    ]
    for r in results:
        gm = gain_margin_text(r.gain_margin_db)
        lines.append(
            f"| {r.plant} | {r.joint} | {r.controller} | "
            f"{r.gains[0]:.3g}, {r.gains[1]:.3g}, {r.gains[2]:.3g} | {gm} | "
            f"{r.phase_margin_deg:.1f} | {r.crossover_rad_s:.3g} | "
            f"{'stable' if r.closed_loop_stable else 'UNSTABLE'} |"
        )
    return "\n".join(lines) + "\n"


def bode_figure(
    payload: float,
    q_ref: ArrayLike,
    gains: Mapping[str, ArrayLike],
    ts: float = STEP,
    *,
    label: str = "",
    path: str | Path | None = None,
):
    """Bode plots of every joint's loop-at-a-time gain L_j around one operating point.

    Parameters are those of :func:`analyze_plant` (payload kg, q_ref rad, controller label
    -> PID gains, ts s, the plant's label for the title). One column a joint; returns the
    matplotlib figure, also saved to ``path`` (PNG) when given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params = ArmParameters(payload=float(payload))
    omega = np.logspace(-1, math.log10(0.999 * math.pi / ts), 600)
    fig, axes = plt.subplots(2, N_JOINTS, figsize=(15, 6.5), sharex=True, constrained_layout=True)
    _, plant_d = arm_channels(params, np.asarray(q_ref, float), ts)
    pid_sets = {}
    for controller, value in gains.items():
        k = _per_joint_gains(value, controller)
        pid_sets[controller] = [
            discrete_pid(k[j, 0], k[j, 1], k[j, 2], ts) for j in range(N_JOINTS)
        ]
    for joint in range(1, N_JOINTS + 1):
        for controller, pids in pid_sets.items():
            loop = loop_at_a_time(plant_d, pids, joint, ts)
            response = loop(np.exp(1j * omega * ts))
            axes[0, joint - 1].semilogx(omega, 20 * np.log10(np.abs(response)), label=controller)
            phase = np.degrees(np.unwrap(np.angle(response)))
            phase -= 360.0 * np.round(phase[0] / 360.0 + 0.25)  # start in (-450, -90]
            axes[1, joint - 1].semilogx(omega, phase, label=controller)
        axes[0, joint - 1].axhline(0, color="k", lw=0.8, ls="--")
        axes[1, joint - 1].axhline(-180, color="k", lw=0.8, ls="--")
        axes[0, joint - 1].set_title(f"joint {joint}")
        axes[1, joint - 1].set_xlabel("frequency (rad/s)")
        for ax in axes[:, joint - 1]:
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("|L| (dB)")
    axes[1, 0].set_ylabel("phase of L (deg)")
    axes[0, 0].legend()
    where = f"'{label}'" if label else f"payload {payload:g} kg"
    fig.suptitle(f"Loop gain C(z)G(z) at q_ref, {where} (Ts = {ts * 1e3:g} ms)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
