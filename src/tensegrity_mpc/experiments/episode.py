"""The one episode loop: a controller drives the simulator until the goal, the bounds or
the time runs out. ``navigate`` (and so ``experiment``) and the controller-driven
collection of ``collect`` and ``loop`` all run their episodes through ``drive``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.interfaces import Controller, Decision, Observation
from tensegrity_mpc.sim import TensegritySim

GOAL_REACHED, LEFT_BOUNDS, TIME_LIMIT = "goal reached", "left the bounds", "time limit"
UNSTABLE = "simulation unstable"  # MuJoCo diverged (and reset itself): not a real failure


@dataclass(frozen=True)
class EpisodeEnd:
    """How an episode ended: ``reason`` is ``GOAL_REACHED``, ``LEFT_BOUNDS``,
    ``TIME_LIMIT`` or ``UNSTABLE``; ``observation`` is the last one."""

    success: bool
    reason: str
    observation: Observation


def drive(
    sim: TensegritySim,
    controller: Controller,
    observation: Observation,
    time_up: Callable[[], bool],
    on_decision: Callable[[Decision], None] | None = None,
    before_step: Callable[[np.ndarray, Decision], None] | None = None,
    after_step: Callable[[Observation, np.ndarray, Decision], None] | None = None,
    after_decision: Callable[[Decision], None] | None = None,
) -> EpisodeEnd:
    """Run ``controller`` (already reset at ``observation``) on ``sim``.

    Each decision's commands are executed one control period at a time; after each, the
    controller observes, then the episode ends if the CoM is within the goal radius, or
    outside the course's bounds, or ``time_up()``; at once if the simulation diverged.
    ``on_decision(decision)`` runs as soon as a decision is made,
    ``before_step(command, decision)`` and ``after_step(observation, command, decision)``
    around every period (recording), ``after_decision(decision)`` once its commands are
    spent (progress), except when the robot left the bounds.
    """
    course = sim.course
    goal = np.array([course.goal.x, course.goal.y])
    if sim.unstable:  # diverged while settling at the start
        return EpisodeEnd(False, UNSTABLE, observation)
    while not time_up():
        decision = controller.next_commands(observation)
        if on_decision is not None:
            on_decision(decision)
        reached = False
        for command in decision.commands:
            if before_step is not None:
                before_step(command, decision)
            observation = sim.step(command)
            if sim.unstable:
                return EpisodeEnd(False, UNSTABLE, observation)
            controller.observe(observation, command)
            if after_step is not None:
                after_step(observation, command, decision)
            com = geometry.robot_center_of_mass(observation.end_caps)[:2]
            if np.linalg.norm(com - goal) <= course.goal.radius:
                reached = True
                break
            if not course.inside_bounds(*com):
                return EpisodeEnd(False, LEFT_BOUNDS, observation)
            if time_up():
                break
        if after_decision is not None:
            after_decision(decision)
        if reached:
            return EpisodeEnd(True, GOAL_REACHED, observation)
    return EpisodeEnd(False, TIME_LIMIT, observation)
