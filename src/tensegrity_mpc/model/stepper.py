"""The GNN as a step-by-step dynamics (the ``StepDynamics`` interface of primitives).

The model predicts ``h`` control steps per call, from the state at the start of those
steps (it is trained so, and MPPI rolls it out so: ``GNNModel.rollout``). A primitive's
runner, though, chooses each command from the observation before it. So each ``step(u)``
calls the model from the state at the start of the current block of ``h`` steps, with the
commands applied in the block so far and ``u`` held for the rest, and returns the
prediction after ``u``; once ``h`` commands are applied, the block's end state starts the
next block. Driven open loop, it therefore predicts exactly what ``GNNModel.rollout``
predicts for the same commands (which holds the last command too where a block is left
unfinished). Calling the model afresh each period and keeping only its first step instead
(before session 37) compounds a step the model was not trained to chain: with the bundled
model the ccw turn turned 18 degrees on flat ground (faces 0 and 1), where MuJoCo turns it
29-30 and the model chained by blocks 27-28.

Used to measure the primitives' SE(2) effect with the learned model, as the paper's A*
baseline does; not a hot path (one model call per control period). It starts from two
observations at rest, which the caller provides (the model never builds a simulator).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import Observation
from tensegrity_mpc.model.dynamics import GNNModel, state_from_history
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
        # The state at the start of the current block of ``model.horizon`` steps.
        self.block_start = state_from_history(
            np.stack([first.end_caps, second.end_caps])[None],
            second.rest_lengths[None],
            np.zeros((1, 1, NUM_ACTUATED_CABLES)),
            model.config.command_history,
            model.dt,
        )
        self.block_commands: list[torch.Tensor] = []  # [6] each, applied in this block
        self.environment = model.config.environment(course).to("cpu", torch.float32).expand(1)
        self.time = 0.0
        self._observation = second

    def observation(self) -> Observation:
        return self._observation

    @torch.no_grad()
    def step(self, u: np.ndarray) -> Observation:
        command = torch.as_tensor(np.clip(u, -1, 1), dtype=torch.float32)
        self.block_commands.append(command)
        applied = len(self.block_commands)
        held = [command] * (self.model.horizon - applied)
        future = torch.stack(self.block_commands + held)[None]  # [1, h, 6]
        output = self.model.step(self.block_start, future, self.environment)
        if applied == self.model.horizon:
            self.block_start, self.block_commands = output.state, []
        self.time += self.params.control_period
        self._observation = Observation(
            time=self.time,
            end_caps=output.end_caps[0, applied - 1].numpy().astype(float),
            rest_lengths=output.rest_lengths[0, applied - 1].numpy().astype(float),
        )
        return self._observation


def gnn_factory(model: GNNModel, resting: RestingObservations):
    """A ``primitives.effects`` dynamics factory over the GNN, each run starting from the
    observations ``resting(course, seed, face)``."""
    return lambda course, seed, face: GNNStepDynamics(model, course, *resting(course, seed, face))
