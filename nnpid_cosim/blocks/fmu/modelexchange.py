"""The run-time of a Model Exchange FMU (FMI 2.0 or 3.0): the block integrates it.

Over each communication step ``[t, t + h]`` the inputs are held (zero-order hold) and the
continuous states are integrated by a stiff-capable solver (:mod:`.solvers`), following the
standard's Model Exchange algorithm:

1. At ``t`` the continuous inputs are set in Continuous-Time Mode (a change restarts the
   integrator, whose history belongs to the old inputs). A change of a discrete input
   (Integer, Boolean, or a Real of variability discrete) is an *input event*: Event Mode,
   set, event iteration.
2. The integrator runs to the earliest of ``t + h`` and the next time event
   (``nextEventTime``), stopping early where an event indicator changes sign (root
   finding: a *state event*).
3. After each integrator step, if the FMU needs it, ``fmi2CompletedIntegratorStep``; an
   ``enterEventMode`` answer is a *step event*.
4. At an event: Event Mode, then ``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates``
   until no further update is needed (the event iteration), the new ``nextEventTime``,
   back to Continuous-Time Mode, and the integrator restarts from the (possibly reset)
   states. A request to terminate the simulation raises FMUError.

The outputs are read at ``t + h`` after the events at ``t + h``. Initialization ends with
the same event iteration (the initial event).
"""

from __future__ import annotations

import collections
from collections.abc import Mapping
from typing import Any

import numpy as np

from .cosim import start_instance
from .description import FMUPort
from .errors import FMUError
from .instance import FMUInstance
from .solvers import make_integrator

__all__ = ["ModelExchangeRun", "MAX_EVENT_ITERATIONS", "MAX_EVENTS_PER_STEP"]

#: Event iterations (``update discrete states`` calls) allowed at one event instant.
MAX_EVENT_ITERATIONS = 1000
#: Events allowed within one communication step (more means chattering / Zeno behaviour).
MAX_EVENTS_PER_STEP = 10_000


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


class ModelExchangeRun:
    """One run of a Model Exchange FMU (see the module docstring).

    Attributes
    ----------
    event_counts : Counter
        Events handled so far in this run, by kind (``"initial"``, ``"time"``,
        ``"state"``, ``"step"``, ``"input"``).
    event_times : deque of (float, str)
        The last 1000 events handled: time (s) and kind.
    """

    def __init__(
        self,
        fmu: FMUInstance,
        inputs: list[FMUPort],
        outputs: list[FMUPort],
        direct_feedthrough: bool,
        solver: str,
        rtol: float,
    ) -> None:
        self.fmu = fmu
        continuous = [p for p in inputs if p.kind == "real" and p.variability == "continuous"]
        discrete = [p for p in inputs if p not in continuous]
        self.continuous_groups = fmu.groups(continuous)
        self.discrete_groups = fmu.groups(discrete)
        self.out_groups = fmu.groups(outputs)
        self.direct_feedthrough = direct_feedthrough
        self.solver = solver
        self.rtol = rtol
        self.needs_completed_step = bool(
            getattr(fmu.model_description.modelExchange, "needsCompletedIntegratorStep", True)
        )
        self.values: dict[str, np.ndarray] = {}
        self.event_counts: collections.Counter = collections.Counter()
        self.event_times: collections.deque = collections.deque(maxlen=1000)
        self.integrator: Any = None
        self.next_time: float | None = None

    # -- events ---------------------------------------------------------------------------

    def _iterate(self, t: float) -> None:
        """The event iteration at ``t`` (the FMU is in Event Mode)."""
        for _ in range(MAX_EVENT_ITERATIONS):
            info = self.fmu.update_discrete_states(t)
            if info.terminate:
                self.fmu.healthy = False
                logged = list(self.fmu.log)[-10:]
                raise FMUError(
                    f"FMU {self.fmu.model_identifier!r} asked to terminate the simulation at "
                    f"t = {t:.9g} s (in the event iteration)"
                    + ("; the FMU logged: " + " | ".join(logged) if logged else ""),
                    function=f"fmi{self.fmu.fmi_major}"
                    + ("NewDiscreteStates" if self.fmu.fmi_major == 2 else "UpdateDiscreteStates"),
                    time=t,
                    log=logged,
                )
            if not info.update_needed:
                break
        else:
            raise FMUError(
                f"FMU {self.fmu.model_identifier!r}: the event iteration at t = {t:.9g} s did "
                f"not converge in {MAX_EVENT_ITERATIONS} iterations"
            )
        self.next_time = info.next_time if info.next_time_defined else None

    def _event(self, t: float, kind: str, groups: list | None = None) -> None:
        """Handle an event at ``t``: Event Mode, (discrete inputs), iteration, restart."""
        self.fmu.enter_event_mode(t)
        if groups:
            self.fmu.flush(groups, t)
        self._iterate(t)
        self.fmu.enter_continuous_time_mode(t)
        self.integrator.reset(t)
        self.event_counts[kind] += 1
        self.event_times.append((t, kind))

    # -- life cycle -----------------------------------------------------------------------

    def initialize(
        self, t0: float, parameters: list[tuple[Any, Any]], tolerance: float | None
    ) -> None:
        start_instance(self.fmu, t0, parameters, tolerance)
        self.fmu.enter_initialization_mode(t0, tolerance)
        self.fmu.exit_initialization_mode(t0)
        self._iterate(t0)
        self.event_counts["initial"] += 1
        self.fmu.enter_continuous_time_mode(t0)
        nx, nz = self.fmu.counts(t0)
        self.integrator = make_integrator(self.solver, self.fmu, nx, nz, t0, self.rtol)
        self._t = t0
        self._primed = False
        self.values = self.fmu.read(self.out_groups, t0)

    def _apply_inputs(self, t: float, inputs: Mapping[str, np.ndarray]) -> None:
        first = not self._primed  # the buffers do not hold the FMU's values yet
        self._primed = True
        if self.fmu.stage(self.continuous_groups, inputs) or (first and self.continuous_groups):
            self.fmu.flush(self.continuous_groups, t)
            self.integrator.reset(t)
        changed = self.fmu.stage(self.discrete_groups, inputs)
        if self.discrete_groups and (changed or first):
            self._event(t, "input", self.discrete_groups)

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict:
        if self.direct_feedthrough and inputs is not None:
            self._apply_inputs(t, inputs)
            self.values = self.fmu.read(self.out_groups, t)
        return self.values

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        self._apply_inputs(t, inputs)
        t_end = t + h
        now = t
        for _ in range(MAX_EVENTS_PER_STEP):
            due = self.next_time
            if due is not None and (due <= now or _close(due, now)):
                self._event(now, "time")  # a time event due now
                continue
            if now >= t_end or _close(now, t_end):
                break
            target = t_end
            if self.next_time is not None and self.next_time < t_end:
                target = self.next_time
            now, root = self.integrator.advance(target)
            step_event = False
            if self.needs_completed_step:
                step_event, terminate = self.fmu.completed_integrator_step(now)
                if terminate:
                    self.fmu.healthy = False
                    raise FMUError(
                        f"FMU {self.fmu.model_identifier!r} asked to terminate the simulation "
                        f"at t = {now:.9g} s (completed integrator step)",
                        time=now,
                        log=list(self.fmu.log)[-10:],
                    )
            if root:
                self._event(now, "state")
            elif step_event:
                self._event(now, "step")
        else:
            raise FMUError(
                f"FMU {self.fmu.model_identifier!r}: more than {MAX_EVENTS_PER_STEP} events "
                f"between t = {t:.9g} s and {t_end:.9g} s (chattering or Zeno behaviour)",
                time=now,
            )
        self._t = t_end
        self.values = self.fmu.read(self.out_groups, t_end)
