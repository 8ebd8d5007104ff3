"""Measurement noise: add seeded white Gaussian noise to a signal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..seeds import resolve_seed
from ._util import as_vector, check_width, common_width
from .base import Block, Port

if TYPE_CHECKING:
    from .symbolic_step import SymbolicStep

__all__ = ["MeasurementNoise"]

ArrayLike = float | Sequence[float] | np.ndarray


class MeasurementNoise(Block):
    """Add white Gaussian noise to the input (a noisy sensor).

    The noise sequence comes from its own ``numpy.random.Generator`` seeded with ``seed`` at
    every :meth:`initialize`, so a run is reproducible and two runs of the same diagram are
    identical. One sample is drawn per update (every step, or every tick with a sample
    period) and held for that update: ``outputs`` is pure.

    Parameters
    ----------
    sigma : float or sequence of float
        Standard deviation of the noise, per element or one for all (same unit as ``u``),
        >= 0.
    seed : int, None or "random"
        Seed of the generator (>= 0). None (the default) is
        :data:`nnpid_cosim.constants.DEFAULT_SEED` (1000), the one default seed of every
        random block; ``"random"`` draws a seed, kept as :attr:`seed` (so it is in
        ``result.seeds`` and written by ``to_toml``). Two noise blocks left at the default
        draw the same stream: give each its own seed for independent sensors.
    width : int, optional
        Port width when ``sigma`` and ``mean`` are scalars (default 1).
    mean : float or sequence of float
        Mean of the noise (a sensor bias), default 0.
    sample_period : float, optional
        Draw a new sample every T seconds (a multiple of the master's step) instead of every
        step; between draws the output is held.
    unit : str
        Unit of the signal; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [width] (unit): the true signal; out ``y`` [width] (unit): the measurement.

    States: ``n`` [width], the current noise sample. Maths: ``y(t_k) = u(t_k) + n_k`` with
    ``n_k ~ N(mean, diag(sigma^2))`` independent over k; ``n_0`` is the first draw after
    seeding. Direct feedthrough.
    """

    direct_feedthrough = True
    random_block = True

    def __init__(
        self,
        sigma: ArrayLike,
        seed: int | str | None = None,
        *,
        width: int | None = None,
        mean: ArrayLike = 0.0,
        sample_period: float | None = None,
        unit: str = "",
    ) -> None:
        seed = resolve_seed(seed, "MeasurementNoise seed")
        w = common_width("MeasurementNoise", sigma=sigma, mean=mean)
        if width is not None:
            if w != 1 and w != width:
                raise ValueError(f"MeasurementNoise: width={width} but sigma/mean have {w}")
            w = check_width(width, "MeasurementNoise width")
        self.sigma = as_vector(sigma, w, "MeasurementNoise sigma")
        if np.any(self.sigma < 0):
            raise ValueError(f"MeasurementNoise sigma must be >= 0, got {sigma!r}")
        self.mean = as_vector(mean, w, "MeasurementNoise mean")
        self.seed = seed
        self.sample_period = sample_period
        self.input_ports = {"u": Port(w, unit, "true signal")}
        self.output_ports = {"y": Port(w, unit, "signal plus noise")}
        self._rng = np.random.default_rng(self.seed)
        self._n = self._draw()

    def _draw(self) -> np.ndarray:
        return self.mean + self.sigma * self._rng.standard_normal(self.sigma.size)

    def initialize(self, t0: float) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._n = self._draw()

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {"y": inputs["u"] + self._n}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        self._n = self._draw()

    symbolic_methods = ("initialize", "outputs", "step", "_draw")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: ``y = u + n`` with the draws tabulated before the loop
        (the generator of :meth:`initialize`, one draw per tick); the state counts the
        draws, so that the final generator and draw are set back after the run."""
        from .symbolic_step import SymbolicStep

        w = self.sigma.size
        seed, mean, sigma = self.seed, self.mean.copy(), self.sigma.copy()

        def table(times: np.ndarray) -> np.ndarray:
            rng = np.random.default_rng(seed)  # what initialize() does, then one draw per tick
            z = rng.standard_normal(w * len(times)).reshape(len(times), w)
            return mean + sigma * z

        def set_state(x):
            draws = int(x[0])  # the number of draws the run made (initialize + steps)
            rng = np.random.default_rng(seed)
            z = rng.standard_normal(w * draws).reshape(draws, w)
            self._rng = rng
            self._n = mean + sigma * z[-1]

        return SymbolicStep(
            ("MeasurementNoise", w), np.ones(1), np.zeros(0),
            outputs=lambda t, x, p, ins, tab: {"y": ins["u"] + tab},
            update=lambda t, x, p, ins, tab: (x + 1.0, None),  # counts the draws
            table_width=w, table=table, set_state=set_state,
        )  # fmt: skip
