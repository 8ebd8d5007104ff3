"""The PID-like network's evaluation and gradient in numpy: the oracle of the laws' actor.

The maths is in :mod:`nnpid_cosim.controllers.actor`; ``actor`` is its
:class:`~nnpid_cosim.controllers.actor.PIDActor` (activation, scales, u_max).
"""

from __future__ import annotations

import numpy as np

from nnpid_cosim.controllers.actor import PIDActor

__all__ = ["phi", "dphi", "command", "evaluate", "gradient"]


def phi(name: str, x: np.ndarray) -> np.ndarray:
    if name == "bipolar":
        return np.tanh(0.5 * x)
    if name == "logistic":
        return 0.5 * (1.0 + np.tanh(0.5 * x))
    return np.clip(x, -1.0, 1.0)


def dphi(name: str, x: np.ndarray) -> np.ndarray:
    if name == "bipolar":
        t = np.tanh(0.5 * x)
        return 0.5 * (1.0 - t * t)
    if name == "logistic":
        t = np.tanh(0.5 * x)
        return 0.25 * (1.0 - t * t)
    return (np.abs(x) < 1.0).astype(float)


def evaluate(
    actor: PIDActor, w: np.ndarray, x: np.ndarray, a2: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Saturated and raw command (V) and the pre-activations for normalised inputs ``x``.

    ``w`` (..., 6) are the weights, ``x`` broadcasts against ``w[..., :3]`` (for a stack of
    points ``w`` (J, m, 6) pass ``x[:, None, :]``); ``a2`` (broadcastable to ``w[..., 1]``)
    is added to the I pre-activation (NNPID-AC's ``integral="recurrence"``).
    """
    pre = w[..., :3] * x
    if a2 is not None:
        pre[..., 1] += a2
    v = actor.u_max * np.einsum("...j,...j->...", w[..., 3:], phi(actor.activation, pre))
    return np.clip(v, -actor.u_max, actor.u_max), v, pre


def command(actor: PIDActor, w: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`evaluate` without the pre-activations: saturated and raw command (V)."""
    u, v, _ = evaluate(actor, w, x)
    return u, v


def gradient(actor: PIDActor, w: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:math:`\\partial v/\\partial w` (V per unit weight), shape (..., 6)."""
    pre = w[..., :3] * x
    hidden = phi(actor.activation, pre)
    dh = dphi(actor.activation, pre)
    g1 = actor.u_max * w[..., 3:] * dh * x
    g2 = actor.u_max * hidden
    return np.concatenate([g1, np.broadcast_to(g2, g1.shape)], axis=-1)
