"""Hybrid MPPI (the paper's Algorithm 1): MPPI while the robot's rolling direction is
aligned with the cost map's descent, a turning primitive when it is not; optionally (not
in the paper) the roll primitive where walls close in on both sides."""

from __future__ import annotations

import math

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.control.base import BaseController
from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE, CostMap, inside_inflated_footprint
from tensegrity_mpc.control.settings import (
    CORRIDOR_ROLL_TOLERANCE_DEGREES,
    HILL_ROLL_TOLERANCE_DEGREES,
    ORIENTATION_TOLERANCE_DEGREES,
)
from tensegrity_mpc.courses import Course
from tensegrity_mpc.courses.summary import distance_to_footprint
from tensegrity_mpc.interfaces import Controller, Decision, Observation
from tensegrity_mpc.primitives import GaitLibrary, PrimitiveRunner, load_gait_library

WIDTH_STEP = 0.01  # m between the points probed across the robot for walls
#: A corridor roll that carried the CoM less than this (m) along the descent direction
#: hands the next decision to MPPI: the roll is not what moves the robot there.
CORRIDOR_ROLL_PROGRESS = 0.02
#: ``settings.CORRIDOR_ROLL_TOLERANCE_DEGREES`` in rad (why it is 25 degrees: there).
CORRIDOR_ROLL_TOLERANCE = math.radians(CORRIDOR_ROLL_TOLERANCE_DEGREES)
#: Up a hill a roll at a slant wider than ``CORRIDOR_ROLL_TOLERANCE`` (``hill_roll_tolerance``
#: above it) starts only where the cost map, this far (m) along the rolling direction, is
#: finite and lower than under the CoM: two to three rolls' climb up rough_hill (8 cm each,
#: benchmarks/climbable_slope.py). Without it rolls 55 degrees off the descent carried the
#: robot into the blocked band at the course's side and out of it (rough_hill, faces 0, 1
#: and 3: 5 of the 12 trials of hybrid_hill_rolling_steep_roll70_faces.toml before it).
SLANTED_ROLL_LOOKAHEAD = 0.2
#: Near the goal, a fall of the distance to it by at least this (m) counts as progress
#: (``near_goal_patience``): smaller changes are the rocking of a robot that stays put.
NEAR_GOAL_PROGRESS = 0.05
#: Near the goal, once ``near_goal_patience`` has run out, Algorithm 1 turns beyond at most
#: this (rad; its own 45 degrees) however wide ``orientation_tolerance`` is: the hill
#: preset's 70 degrees left a robot 0.35-0.5 m from the goal, facing 60-70 degrees off the
#: way to it, to MPPI for the last 420 s (rough_hill, terrain-aware model, seed 18), where
#: no 2 s or 4 s plan, random or primitive, gained ground in MuJoCo
#: (benchmarks/planning_agreement.py).
NEAR_GOAL_TOLERANCE = math.radians(ORIENTATION_TOLERANCE_DEGREES)
#: Algorithm 1's neighbourhood radius R (m): the descent is read over a square of this
#: half-side, and MPPI decides within it of the goal's circle.
NEIGHBOURHOOD_RADIUS = 0.3


def last_progress(
    last: tuple[float, float] | None, distance: float, now: float
) -> tuple[float, float]:
    """The near-goal clock: ``(distance m, time s)`` of the last progress towards the
    goal, given the previous one ``last`` (``None`` at the start) and the robot
    ``distance`` from the goal at ``now``: a fall by ``NEAR_GOAL_PROGRESS`` below the
    distance last counted is progress."""
    if last is None or distance < last[0] - NEAR_GOAL_PROGRESS:
        return (distance, now)
    return last


def free_width(point: np.ndarray, across: np.ndarray, walls: list, limit: float) -> float:
    """The free width (m) across a ground ``point`` ``[2]``: the distance to the first
    wall footprint along ``across`` (a unit ``[2]``) plus that along ``-across``, each
    probed every ``WIDTH_STEP`` up to ``limit`` (a side with no wall within it counts
    ``limit``)."""
    steps = np.arange(1, math.floor(limit / WIDTH_STEP) + 1) * WIDTH_STEP
    width = 0.0
    for side in (1.0, -1.0):
        points = point[None, :] + side * steps[:, None] * across[None, :]
        hit = np.zeros(len(steps), dtype=bool)
        for box in walls:
            hit |= inside_inflated_footprint(points, box, 0.0)
        width += float(steps[np.argmax(hit)]) if hit.any() else limit
    return width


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
    (docs/results/contact_weighting/README.md). ``corridor_width`` (m, 0: off; not in the
    paper): where MPPI would decide but the free width across the descent direction is
    below it, the roll primitive rolls along the descent instead (forward or backward,
    whichever faces it): in the narrow passage the roll primitive, open loop,
    climbs 2.0-3.3 cm/s from every face, MPPI over the bundled GNN about 1 cm/s
    (docs/results/tight_spaces/README.md). ``near_goal_patience`` (s, 0: MPPI always
    decides near the goal; not in the paper): near the goal MPPI decides only while the
    distance to the goal fell by ``NEAR_GOAL_PROGRESS`` (below the distance last counted
    as progress) within the last ``near_goal_patience`` s; after that Algorithm 1's switch
    applies there too (beyond ``NEAR_GOAL_TOLERANCE`` at most), until the next such fall.
    MPPI alone hardly turns, and a robot that reaches the goal's neighbourhood facing across
    the way to it stays there: incline, seed 4, stood 0.5-0.6 m from the goal for the last
    230 s, facing 50-80 degrees off it; flat_obstacles, seed 4, 0.35 m from it for 780 s
    before it slid in.
    ``realign_tolerance`` (rad, 0: off; not in the paper): after a stall release (the
    ``forget_plan`` that ``StallRecovery`` calls), the next decision takes Algorithm 1's
    switch with this tolerance instead of ``alpha``, so that a robot MPPI could not move
    faces the way to go more closely before MPPI tries again: obstacle_course_3d, seed 4,
    stood at the final wall's end for 570 s, its heading 7-45 degrees off the descent,
    inside ``alpha``, through 15 releases. ``gaits``: the library its primitives play
    (default: the bundled gaits). ``hill_rolling`` (not in the paper): where MPPI would
    decide but the way leads up ground steeper than ``HILL_ROLL_GRADE``, the roll
    primitive rolls along it instead, as in a corridor: with the hill gaits it climbs
    7 degrees head-on, which MPPI over the GNN does not find. ``hill_roll_tolerance``
    (rad): up a hill the roll primitive rolls while the heading (either way) is within it
    of the descent (in a corridor ``CORRIDOR_ROLL_TOLERANCE``); between it and ``alpha``
    MPPI decides. At ``alpha`` MPPI decides up a hill only after a roll that stalled."""

    name = "hybrid"

    def __init__(
        self,
        mppi: Controller,
        cost_map: CostMap,
        course: Course,
        radius: float = NEIGHBOURHOOD_RADIUS,
        alpha: float = math.radians(ORIENTATION_TOLERANCE_DEGREES),
        switchbacks: bool = False,
        mppi_near_ceilings: bool = False,
        corridor_width: float = 0.0,
        near_goal_patience: float = 0.0,
        realign_tolerance: float = 0.0,
        gaits: GaitLibrary | None = None,
        hill_rolling: bool = False,
        hill_roll_tolerance: float = math.radians(HILL_ROLL_TOLERANCE_DEGREES),
    ) -> None:
        self.mppi, self.cost_map, self.course = mppi, cost_map, course
        self.gaits = gaits or load_gait_library()
        self.hill_rolling, self.hill_roll_tolerance = hill_rolling, hill_roll_tolerance
        self.corridor_width, self.near_goal_patience = corridor_width, near_goal_patience
        self._near_goal_best: tuple[float, float] | None = None  # (distance m, time s)
        self.realign_tolerance = realign_tolerance
        self._realign = False  # a stall release happened: the next decision realigns
        self.walls = [box for box in course.boxes if box.kind == "wall"]
        self._roll_start: tuple[np.ndarray, np.ndarray] | None = None  # (CoM [2], descent [2])
        self._roll_stalled = False
        self.radius, self.alpha, self.switchbacks = radius, alpha, switchbacks
        self.ceilings = (
            [box for box in course.boxes if box.kind == "ceiling"] if mppi_near_ceilings else []
        )
        self.primitive: PrimitiveRunner | None = None

    def reset(self, observation: Observation) -> None:
        self.mppi.reset(observation)
        self.primitive = None
        self._roll_start, self._roll_stalled = None, False
        self._near_goal_best = None
        self._realign = False

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.mppi.observe(observation, command)

    def forget_plan(self) -> None:
        """Drop MPPI's warm start; ``StallRecovery`` calls it after a release."""
        self.mppi.forget_plan()
        self._realign = self.realign_tolerance > 0

    def near_ceiling(self, com: np.ndarray) -> bool:
        """Is the ground point ``com`` ``[2]`` (m) within ``radius`` of a ceiling's
        footprint? (Always false unless ``mppi_near_ceilings``.)"""
        return any(distance_to_footprint(com, box) < self.radius for box in self.ceilings)

    def in_corridor(self, com: np.ndarray, descent: np.ndarray) -> bool:
        """Is the free width at ``com`` ``[2]`` across the way to go, ``descent`` ``[2]``,
        below ``corridor_width``? (Always false when it is 0.) Across the descent, not the
        heading: a corridor is as wide as it is whichever way the robot faces."""
        length = float(np.linalg.norm(descent))
        if self.corridor_width <= 0 or not self.walls or length < 1e-12:
            return False
        across = np.array([-descent[1], descent[0]]) / length
        return free_width(com, across, self.walls, self.corridor_width) < self.corridor_width

    def patient_near_goal(self, distance: float, now: float) -> bool:
        """Does MPPI still decide near the goal, ``distance`` (m) from it at ``now`` (s)?
        Yes with no patience set; else only while the distance fell by
        ``NEAR_GOAL_PROGRESS`` below the distance last counted as progress within the last
        ``near_goal_patience`` s. The clock runs everywhere, not only near the goal: a
        robot that rocks in and out of the goal's neighbourhood (incline, seed 4: 0.52
        to 0.68 m for 90 s) makes no progress by it."""
        if self.near_goal_patience <= 0:
            return True
        self._near_goal_best = last_progress(self._near_goal_best, distance, now)
        return now - self._near_goal_best[1] < self.near_goal_patience

    @staticmethod
    def aligned(
        heading: np.ndarray, descent: np.ndarray, tolerance: float = CORRIDOR_ROLL_TOLERANCE
    ) -> bool:
        """Is the rolling direction ``heading`` ``[2]`` (either way) within ``tolerance``
        (rad) of ``descent`` ``[2]``?"""
        return turn_choice(heading, descent, tolerance) == "mppi"

    def roll_descends(self, com: np.ndarray, along: np.ndarray) -> bool:
        """Is the cost map ``SLANTED_ROLL_LOOKAHEAD`` along the unit rolling direction
        ``along`` ``[2]`` from ``com`` ``[2]`` (m) finite and lower than at ``com``?"""
        ahead = com + SLANTED_ROLL_LOOKAHEAD * along / max(float(np.linalg.norm(along)), 1e-12)
        here, there = self.cost_map.value_at(*com), self.cost_map.value_at(*ahead)
        return bool(np.isfinite(there) and there < here)

    def next_commands(self, observation: Observation) -> Decision:
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        if self.primitive is not None:
            command = self.primitive.command(observation)
            if not self.primitive.done:
                return Decision(command[None], self.primitive.name)
            self.primitive = None
            if self._roll_start is not None:  # a corridor roll just ended: did it move us?
                start, along = self._roll_start
                self._roll_stalled = float((com - start) @ along) < CORRIDOR_ROLL_PROGRESS
                self._roll_start = None
        goal = np.array([self.course.goal.x, self.course.goal.y])
        distance = float(np.linalg.norm(com - goal))
        patient = self.patient_near_goal(distance, observation.time)
        in_reach = distance < self.radius + self.course.goal.radius
        near_goal = in_reach and patient
        descent = self.cost_map.descent_direction(com, self.radius)
        heading = geometry.heading_vector(observation.end_caps)
        alpha = self.alpha
        if in_reach and not patient:
            alpha = min(alpha, NEAR_GOAL_TOLERANCE)
        if self._realign:
            alpha, self._realign = self.realign_tolerance, False
        if self.switchbacks:
            descent, tolerance = self.cost_map.switchback_direction(com, descent, heading)
            alpha = alpha if tolerance is None else tolerance
        # In a corridor the way to the goal is along it, to its very end: there the hybrid
        # keeps turning and rolling (in two probe episodes MPPI alone stalled there, 0.38
        # and 0.43 m short of the goal).
        corridor, ceiling = self.in_corridor(com, descent), self.near_ceiling(com)
        # Up a hill (hill_rolling) the roll primitive climbs as it rolls along a corridor.
        uphill = self.hill_rolling and self.cost_map.leads_up_a_hill(com, descent, HILL_ROLL_GRADE)
        roll_along = corridor or uphill
        # A corridor's walls leave less room to roll at a slant than a hill does.
        roll_tolerance = CORRIDOR_ROLL_TOLERANCE if corridor else self.hill_roll_tolerance
        mppi_decides = (near_goal and not roll_along) or ceiling
        choice = "mppi" if mppi_decides else turn_choice(heading, descent, alpha)
        if choice == "mppi":
            rolls = roll_along and not ceiling and not self._roll_stalled
            if rolls and self.aligned(heading, descent, roll_tolerance):
                forward = heading @ descent >= 0
                slanted = not self.aligned(heading, descent)  # beyond the corridor's
                if not slanted or self.roll_descends(com, heading if forward else -heading):
                    choice = "roll_forward" if forward else "roll_backward"
            if choice != "mppi":
                self._roll_start = (com, descent / max(np.linalg.norm(descent), 1e-12))
            else:
                self._roll_stalled = False  # one MPPI decision, then rolling may resume
                return self.mppi.next_commands(observation)
        self.primitive = PrimitiveRunner(choice, library=self.gaits)
        self.primitive.start(observation)
        return Decision(self.primitive.command(observation)[None], choice)
