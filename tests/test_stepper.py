"""The GNN as a step-wise dynamics (``model.stepper``), which measures the primitives'
effects for the A* baselines: it must predict what the model's own rollout predicts."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import resting_model_state

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.stepper import GNNStepDynamics
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES
from tensegrity_mpc.sim import resting_observations


def test_driven_open_loop_the_step_wise_gnn_predicts_its_rollout():
    # Before session 37 each step called the model afresh and kept its first step only:
    # after one block of 20 steps its end caps were 4 mm from the rollout's here, and the
    # ccw turn that A* plans with turned two thirds of what the rollout turns.
    model, _ = load_model(bundled_model_path())
    course = load_course("flat_obstacles")
    first, second = resting_observations(course, 0, 0)
    h = model.horizon
    commands = np.random.default_rng(0).uniform(-1.0, 1.0, (2 * h + 7, NUM_ACTUATED_CABLES))
    stepper = GNNStepDynamics(model, course, first, second)
    observed = [stepper.step(command) for command in commands]
    state = resting_model_state(model, course, samples=1)  # the stepper's start, seed 0 face 0
    environment = model.config.environment(course).to("cpu", torch.float32).expand(1)
    with torch.no_grad():
        rollout = model.rollout(
            state, torch.as_tensor(commands, dtype=torch.float32)[None], environment, fast=False
        )
    # At the ends of whole blocks of h steps and at the last step (a block left unfinished,
    # whose last command the rollout holds too) the two are the same computation.
    for index in (h - 1, 2 * h - 1, len(commands) - 1):
        caps = rollout.end_caps[0, index].numpy()
        rest = rollout.rest_lengths[0, index].numpy()
        assert np.max(np.abs(observed[index].end_caps - caps)) < 1e-6, index
        assert np.max(np.abs(observed[index].rest_lengths - rest)) < 1e-6, index
    assert observed[-1].time == pytest.approx(len(commands) * model.params.control_period)
