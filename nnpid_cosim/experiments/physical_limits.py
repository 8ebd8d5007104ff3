"""The physical limits of ``reproduce``'s scenarios (T_min), solved beside the campaigns.

Each step scenario from rest to rest has a minimum move time T_min
(:func:`~nnpid_cosim.analysis.physical_limit.minimum_time`: a minimum-time optimal control
problem of the arm with the same |u| <= 5 V, solved by IPOPT), the yardstick of Table 1's
``Ts / T_min`` column. The five problems take about 12 s of one core. They do not depend on
any run, so :func:`start_physical_limits` solves them in a process of their own while the
campaigns run, instead of after them on one core while the other waits; :meth:`PendingLimits.result`
collects them when the outputs need them. The process ignores Ctrl-C: the command's Ctrl-C
ends it (:meth:`PendingLimits.cancel`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np

__all__ = ["physical_limits", "start_physical_limits", "PendingLimits"]


def physical_limits(scenarios: Sequence[str]) -> dict[str, float]:
    """scenario -> T_min (s) of each step from rest to rest, NaN where IPOPT failed (the
    failure printed on standard error); the scenarios with a reference signal or a payload
    change have none. One move of one plant is solved once (``sensor-spike`` is
    ``no-load``'s move)."""
    from nnpid_cosim.analysis.physical_limit import minimum_time
    from nnpid_cosim.experiments.scenarios import get_scenario
    from nnpid_cosim.plants import ArmParameters

    t_min: dict[str, float] = {}
    solved: dict[tuple, float] = {}
    for name in scenarios:
        scenario = get_scenario(name)
        if scenario.reference is not None or scenario.payload_change is not None:
            continue  # not a step from rest to rest: no minimum move time
        key = (scenario.q0, scenario.q_ref, scenario.payload, scenario.plant_parameters)
        if key in solved:
            t_min[name] = solved[key]
            continue
        try:
            params = ArmParameters(**dict(scenario.plant_parameters), payload=scenario.payload)
            q0, q_ref = np.array(scenario.q0), np.array(scenario.q_ref)
            t_min[name] = solved[key] = float(minimum_time(q0, q_ref, params).t_min)
        except Exception as exc:  # noqa: BLE001 - report, keep the other outputs
            print(f"physical limit of {name} failed: {exc}", file=sys.stderr)
            t_min[name] = float("nan")
    return t_min


class PendingLimits:
    """The physical limits being solved by a worker process (:func:`start_physical_limits`)."""

    def __init__(self, scenarios: Sequence[str]) -> None:
        from nnpid_cosim.experiments.sweep.engines import _mp_context
        from nnpid_cosim.experiments.sweep.interrupt import ignore_sigint

        self._pool = ProcessPoolExecutor(1, mp_context=_mp_context(), initializer=ignore_sigint)
        self._future: Future = self._pool.submit(physical_limits, list(scenarios))

    def result(self) -> dict[str, float]:
        """Wait for the limits and return them (as :func:`physical_limits`). When the worker
        itself fails (it died), the failure is reported on standard error and no limit is
        returned (an empty mapping: Table 1 then has no ``Ts / T_min`` column)."""
        try:
            return self._future.result()
        except KeyboardInterrupt:
            self.cancel()
            raise
        except Exception as exc:  # noqa: BLE001 - the outputs go on without T_min
            print(f"physical limits failed: {exc}", file=sys.stderr)
            return {}
        finally:
            self._pool.shutdown(wait=False, cancel_futures=True)

    def cancel(self) -> None:
        """Stop solving: end the worker (its problems are lost, nothing else)."""
        for process in list(getattr(self._pool, "_processes", {}).values()):
            process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


def start_physical_limits(scenarios: Sequence[str]) -> PendingLimits:
    """Start solving the physical limits of ``scenarios`` in a worker process and return at
    once (module docstring)."""
    return PendingLimits(scenarios)
