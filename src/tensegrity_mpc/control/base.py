"""What every controller shares: a base class with the no-op parts of the ``Controller``
contract (``tensegrity_mpc.interfaces.Controller``), and the modes that count as MPPI."""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.interfaces import Decision, Observation

#: Decision modes chosen by an MPPI solve (the learned model's or the oracle's).
MPPI_MODES = ("mppi", "oracle-mppi")


class BaseController:
    """A controller with nothing to do on ``reset``, ``observe`` or ``forget_plan``;
    subclasses implement ``next_commands``."""

    name = "controller"

    def reset(self, observation: Observation) -> None:
        """Called once, with the first observation of an episode."""

    def next_commands(self, observation: Observation) -> Decision:
        raise NotImplementedError

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        """Called after every executed control period."""

    def forget_plan(self) -> None:
        """Drop any warm start, so that the next plan starts from scratch."""
