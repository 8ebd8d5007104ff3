"""The seed policy: one default seed for every random block, ``"random"`` drawn and recorded.

Every random block (a learning controller's initial weights, measurement noise) takes a
``seed``:

- an int >= 0: that seed;
- ``None`` or not given: :data:`~nnpid_cosim.constants.DEFAULT_SEED` (1000), the same default
  for the blocks, ``simulate``, ``run_scenario`` and the controller FMUs, so a run that names
  no seed is reproducible;
- ``"random"``: a fresh seed drawn from the operating system's entropy, in [0, 2**32), which
  the block keeps as its ``seed``, so the run is recorded (``SimulationResult.seeds``, the
  CSV's JSON sidecar, ``Diagram.to_toml``) and can be repeated.

A block is *random* when it has an integer attribute ``seed`` and a true class attribute
``random_block`` (:func:`block_seed`); a PID controller has a ``seed`` that draws nothing and
is not reported.
"""

from __future__ import annotations

import secrets
from typing import Any

import numpy as np

from .constants import DEFAULT_SEED

__all__ = ["DEFAULT_SEED", "RANDOM_SEED", "block_seed", "draw_seed", "resolve_seed"]

#: The value of ``seed`` that asks for a fresh, recorded seed.
RANDOM_SEED = "random"


def draw_seed() -> int:
    """A fresh seed in [0, 2**32) from the operating system's entropy (``secrets``)."""
    return secrets.randbelow(2**32)


def resolve_seed(seed: Any, what: str = "seed") -> int:
    """The integer seed a block uses for ``seed`` (see the module docstring).

    Parameters
    ----------
    seed : int, None or "random"
        An int >= 0, None for :data:`DEFAULT_SEED`, or ``"random"`` for a drawn seed.
    what : str
        The name of the parameter, for the error message (``"MeasurementNoise seed"``).

    Raises
    ------
    ValueError
        For anything else (a bool, a float, a negative int, another string).
    """
    if seed is None:
        return DEFAULT_SEED
    if isinstance(seed, str) and seed == RANDOM_SEED:
        return draw_seed()
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(
            f"{what} must be an int >= 0, None (the default seed {DEFAULT_SEED}) or "
            f"{RANDOM_SEED!r} (a fresh seed, recorded), got {seed!r}"
        )
    return int(seed)


def block_seed(block: Any) -> int | None:
    """The seed of a random block (``random_block`` true and an int ``seed``), else None."""
    if not getattr(block, "random_block", False):
        return None
    seed = getattr(block, "seed", None)
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return int(seed)
    return None
