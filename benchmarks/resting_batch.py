"""The start the speed benchmarks time from: the robot at rest at a course's start (two
observations, no past commands), repeated for ``samples`` rollouts, and the course's
surfaces expanded over them."""

from __future__ import annotations

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.model.dynamics import GNNModel, state_from_history
from tensegrity_mpc.model.environment import EnvironmentTensors, environment_tensors
from tensegrity_mpc.model.graph import RobotState
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES
from tensegrity_mpc.sim import TensegritySim


def resting_batch(
    model: GNNModel, course: Course, samples: int, device: str = "cpu"
) -> tuple[RobotState, EnvironmentTensors]:
    """``(state [samples, ...], environment [samples, E, ...])`` on ``device``, float32."""
    sim = TensegritySim(course, seed=0)
    previous = sim.reset()
    current = sim.step(np.zeros(NUM_ACTUATED_CABLES))
    state = state_from_history(
        np.stack([previous.end_caps, current.end_caps])[None].repeat(samples, 0),
        np.repeat(current.rest_lengths[None], samples, 0),
        np.zeros((samples, 1, NUM_ACTUATED_CABLES)),
        model.config.command_history,
        model.dt,
        device=device,
    )
    environment = environment_tensors(course, model.config.flat_ground_only)
    return state, environment.to(device, torch.float32).expand(samples)
