"""The GNN as a step-by-step dynamics (the ``StepDynamics`` interface of primitives).

Each ``step(u)`` asks the model for its next ``h`` steps under ``u`` held, and keeps the
first: one model call per control period. Used to measure the primitives' SE(2) effect
with the learned model, as the paper's A* baseline does; not a hot path. It starts from
two observations at rest, which the caller provides (the model never builds a simulator).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import Observation
from tensegrity_mpc.model.dynamics import GNNModel, state_from_history
from tensegrity_mpc.model.graph import RobotState
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

#: ``(course, seed, face) -> (first, second)``: two observations of the robot at rest.
RestingObservations = Callable[[Course, int, int], tuple[Observation, Observation]]


class GNNStepDynamics:
    """Starts from two observations at rest (``first``, then ``second`` one period later,
    after a zero command), then predicts alone."""

    def __init__(
        self, model: GNNModel, course: Course, first: Observation, second: Observation
    ) -> None:
        self.model, self.params = model, model.params
        self.state = state_from_history(
            np.stack([first.end_caps, second.end_caps])[None],
            second.rest_lengths[None],
            np.zeros((1, 1, NUM_ACTUATED_CABLES)),
            model.config.command_history,
            model.dt,
        )
        self.environment = model.config.environment(course).to("cpu", torch.float32).expand(1)
        self.time = 0.0
        self._observation = second

    def observation(self) -> Observation:
        return self._observation

    @torch.no_grad()
    def step(self, u: np.ndarray) -> Observation:
        command = torch.as_tensor(np.clip(u, -1, 1), dtype=torch.float32)
        command = command.reshape(1, 1, NUM_ACTUATED_CABLES)
        output = self.model.step(
            self.state, command.expand(1, self.model.horizon, NUM_ACTUATED_CABLES), self.environment
        )
        history = torch.cat([self.state.command_history, command], dim=1)[:, 1:]
        self.state = RobotState(
            end_caps=output.end_caps[:, 0],
            velocities=output.velocities[:, 0],
            rest_lengths=output.rest_lengths[:, 0],
            command_history=history,
        )
        self.time += self.params.control_period
        self._observation = Observation(
            time=self.time,
            end_caps=self.state.end_caps[0].numpy().astype(float),
            rest_lengths=self.state.rest_lengths[0].numpy().astype(float),
        )
        return self._observation


def gnn_factory(model: GNNModel, resting: RestingObservations):
    """A ``primitives.effects`` dynamics factory over the GNN, each run starting from the
    observations ``resting(course, seed, face)``."""
    return lambda course, seed, face: GNNStepDynamics(model, course, *resting(course, seed, face))
