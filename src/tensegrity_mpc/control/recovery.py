"""Stall recovery (not in the paper): release every cable when MPPI makes no progress.

Measured: greedy plans can squash the robot flat (CoM 2-3 cm up instead of 8), a pose
from which no 2 s plan looks better than any other; reeling every cable out stands it up
again in about 1 s. See ``MPPISettings.stall_time``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.control.base import MPPI_MODES, BaseController
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.interfaces import Controller, Decision, Observation
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES


class StallRecovery(BaseController):
    """Wraps an MPPI-based controller with the stall recovery of ``MPPISettings``.

    After a release the wrapped controller's MPPI warm start is dropped: ``forget_plan``
    if given, else the wrapped controller's own ``forget_plan()``. Only MPPI decisions
    count towards a stall: turning primitives move the CoM little by design, so any other
    decision empties the history and a stall needs ``stall_time`` s of MPPI.
    """

    def __init__(
        self,
        inner: Controller,
        settings: MPPISettings,
        control_period: float,
        forget_plan: Callable[[], None] | None = None,
    ) -> None:
        self.inner, self.settings = inner, settings
        # A controller without a warm start (no forget_plan) has nothing to forget.
        fallback = getattr(inner, "forget_plan", lambda: None)
        self._forget_plan = forget_plan if forget_plan is not None else fallback
        self.name = inner.name
        self.release_steps = max(1, round(settings.release_time / control_period))
        self.history: list[tuple[float, np.ndarray]] = []  # MPPI decisions: (time s, CoM [2] m)
        self.releases = 0

    def reset(self, observation: Observation) -> None:
        self.inner.reset(observation)
        self.history = []
        self.releases = 0

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.inner.observe(observation, command)

    def forget_plan(self) -> None:
        self._forget_plan()

    def stalled(self, now: float, com: np.ndarray) -> bool:
        """Whether the last ``stall_time`` s were all MPPI and the CoM stayed near ``com``."""
        if not self.history or self.history[0][0] > now - self.settings.stall_time + 1e-9:
            return False  # less than a whole window of MPPI since the start, a turn or a release
        points = np.array([point for _, point in self.history])
        return bool(np.all(np.linalg.norm(points - com, axis=1) < self.settings.stall_distance))

    def next_commands(self, observation: Observation) -> Decision:
        now = observation.time
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        if self.stalled(now, com):
            self.history, self.releases = [], self.releases + 1
            self.forget_plan()
            return Decision(np.full((self.release_steps, NUM_ACTUATED_CABLES), -1.0), "release")
        decision = self.inner.next_commands(observation)
        if decision.mode not in MPPI_MODES:
            self.history = []
            return decision
        self.history.append((now, com))
        # Keep one entry older than the window: it shows the window is whole.
        while len(self.history) > 1 and self.history[1][0] <= now - self.settings.stall_time:
            self.history.pop(0)
        return decision
