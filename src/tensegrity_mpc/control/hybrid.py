"""Hybrid MPPI (the paper's Algorithm 1): MPPI while the robot's rolling direction is
aligned with the cost map's descent, a turning primitive when it is not."""

from __future__ import annotations

import math

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.control.base import BaseController
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.courses import Course
from tensegrity_mpc.courses.summary import distance_to_footprint
from tensegrity_mpc.interfaces import Controller, Decision, Observation
from tensegrity_mpc.primitives import PrimitiveRunner


def turn_choice(heading: np.ndarray, descent: np.ndarray, alpha: float) -> str:
    """Algorithm 1's switch: ``"mppi"`` when the heading or its opposite is within
    ``alpha`` (rad) of the descent direction, else ``"ccw"`` or ``"cw"``.

    The signed differences are taken towards the descent direction from the heading and
    from its opposite; the smaller in magnitude decides (the algorithm's ``min``). A
    positive difference (descent counter-clockwise of the nearer rolling direction) in
    ``(alpha, pi/2]`` turns ``ccw``; a negative one turns ``cw``. (The paper's figure
    caption names the turns the other way round; the algorithm's rule is the one that
    turns towards the descent direction, so it is the one followed.)
    """
    if np.linalg.norm(descent) < 1e-12:
        return "mppi"
    forward = math.atan2(heading[0] * descent[1] - heading[1] * descent[0], heading @ descent)
    backward = math.atan2(-heading[0] * descent[1] + heading[1] * descent[0], -heading @ descent)
    difference = forward if abs(forward) <= abs(backward) else backward
    if abs(difference) <= alpha:
        return "mppi"
    return "ccw" if alpha < difference <= math.pi / 2 else "cw"


class HybridController(BaseController):
    """Hybrid MPPI (Algorithm 1): ``mppi`` when aligned with the cost descent within
    ``alpha`` (rad, over a neighbourhood of ``radius`` m), else a turning primitive run to
    its end. Near the goal MPPI always decides. ``switchbacks``: on hills steeper than the
    robot climbs head-on, the descent direction slants to one side
    (``CostMap.switchback_direction``; not in the paper). ``mppi_near_ceilings``: MPPI also
    decides where the CoM is within ``radius`` of a ceiling's footprint (not in the paper):
    the turn primitives were made for a robot at full height, and on low_clearance the
    failures spent a median 63 % of their time at the block in turns, the successes 14 %
    (docs/results/contact_weighting/README.md)."""

    name = "hybrid"

    def __init__(
        self,
        mppi: Controller,
        cost_map: CostMap,
        course: Course,
        radius: float = 0.3,
        alpha: float = math.radians(45.0),
        switchbacks: bool = False,
        mppi_near_ceilings: bool = False,
    ) -> None:
        self.mppi, self.cost_map, self.course = mppi, cost_map, course
        self.radius, self.alpha, self.switchbacks = radius, alpha, switchbacks
        self.ceilings = (
            [box for box in course.boxes if box.kind == "ceiling"] if mppi_near_ceilings else []
        )
        self.primitive: PrimitiveRunner | None = None

    def reset(self, observation: Observation) -> None:
        self.mppi.reset(observation)
        self.primitive = None

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.mppi.observe(observation, command)

    def forget_plan(self) -> None:
        self.mppi.forget_plan()

    def near_ceiling(self, com: np.ndarray) -> bool:
        """Is the ground point ``com`` ``[2]`` (m) within ``radius`` of a ceiling's
        footprint? (Always false unless ``mppi_near_ceilings``.)"""
        return any(distance_to_footprint(com, box) < self.radius for box in self.ceilings)

    def next_commands(self, observation: Observation) -> Decision:
        if self.primitive is not None:
            command = self.primitive.command(observation)
            if not self.primitive.done:
                return Decision(command[None], self.primitive.name)
            self.primitive = None
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        goal = np.array([self.course.goal.x, self.course.goal.y])
        near_goal = np.linalg.norm(com - goal) < self.radius + self.course.goal.radius
        descent = self.cost_map.descent_direction(com, self.radius)
        heading = geometry.heading_vector(observation.end_caps)
        alpha = self.alpha
        if self.switchbacks:
            descent, tolerance = self.cost_map.switchback_direction(com, descent, heading)
            alpha = alpha if tolerance is None else tolerance
        choice = (
            "mppi" if near_goal or self.near_ceiling(com) else turn_choice(heading, descent, alpha)
        )
        if choice == "mppi":
            return self.mppi.next_commands(observation)
        self.primitive = PrimitiveRunner(choice)
        self.primitive.start(observation)
        return Decision(self.primitive.command(observation)[None], choice)
