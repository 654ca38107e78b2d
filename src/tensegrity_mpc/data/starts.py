"""Starts along a course's route, for controller episodes that reach its hard parts.

From the course's own start a controller spends most of an episode getting to where it
fails: MPPI alone reaches the narrow passage's mouth after about 145 s, and there the
bundled GNN ranks its candidates no better than chance (Spearman 0.05,
``benchmarks/planning_agreement.py``, docs/results/exploration/). ``start_on_route``
puts the start anywhere along the wavefront's path from the course's start to its goal,
facing along the path give or take ``ROUTE_HEADING_JITTER``, so that a dataset of short
episodes covers the corners, the passage and the ceiling's entry as the controller meets
them, and the misaligned approaches it gets into there.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import ValidationError

from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import Course
from tensegrity_mpc.courses.summary import distance_to_footprint
from tensegrity_mpc.courses.variants import MAX_ATTEMPTS

#: rad, largest turn of the start heading away from the route's direction either way.
ROUTE_HEADING_JITTER = math.radians(45.0)
#: m, least distance from the start to a wall's or ceiling's footprint: the resting
#: robot reaches 0.167 m from its CoM plus an end cap's 0.0175 m radius (measured from the
#: six rest poses), so it fits, whatever its heading, in the narrow passage's 0.40 m.
ROUTE_CLEARANCE = 0.19
#: m, beyond the goal's radius: a start closer to the goal would end its episode at once.
ROUTE_GOAL_MARGIN = 0.2
#: The route is the navigation controllers' own: their cost map under this preset (its
#: clearance penalty keeps the path off the walls).
ROUTE_PRESET = "tuned"
#: m, the distance over which the route's direction at a point is taken.
ROUTE_DIRECTION_SPAN = 0.1


def route_of(course: Course) -> np.ndarray:
    """The wavefront's path ``[N, 2]`` (m) from the course's start to its goal, on the
    cost map the navigation controllers use (``CostMap.route``)."""
    cost_map = CostMap.from_settings(course, MPPIOptions(preset=ROUTE_PRESET).settings())
    return cost_map.route(course.start.x, course.start.y)


def _point_at(route: np.ndarray, lengths: np.ndarray, along: float) -> np.ndarray:
    """The point ``[2]`` (m) ``along`` m down ``route`` ``[N, 2]`` (cumulative ``lengths``
    ``[N]``), clamped to its ends."""
    return np.array([np.interp(along, lengths, route[:, axis]) for axis in range(2)])


def _clear(course: Course, point: np.ndarray) -> bool:
    blocking = [box for box in course.boxes if box.kind in ("wall", "ceiling")]
    far_from_goal = math.hypot(point[0] - course.goal.x, point[1] - course.goal.y) >= (
        course.goal.radius + ROUTE_GOAL_MARGIN
    )
    return far_from_goal and all(
        distance_to_footprint(point, box) >= ROUTE_CLEARANCE for box in blocking
    )


def start_on_route(course: Course, rng: np.random.Generator) -> Course:
    """``course`` with its start at a point drawn uniformly by length along its route,
    clear of walls and ceilings by ``ROUTE_CLEARANCE`` and of the goal, the heading the
    route's direction there plus a uniform turn of up to ``ROUTE_HEADING_JITTER``. After
    ``MAX_ATTEMPTS`` draws that are not clear (or a course whose start cannot reach its
    goal), the course's own start."""
    route = route_of(course)
    if len(route) < 2:
        return course
    lengths = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))]
    for _ in range(MAX_ATTEMPTS):
        along = rng.uniform(0.0, lengths[-1])
        point = _point_at(route, lengths, along)
        direction = _point_at(route, lengths, along + ROUTE_DIRECTION_SPAN) - _point_at(
            route, lengths, along - ROUTE_DIRECTION_SPAN
        )
        heading = math.atan2(direction[1], direction[0]) + rng.uniform(
            -ROUTE_HEADING_JITTER, ROUTE_HEADING_JITTER
        )
        heading = math.atan2(math.sin(heading), math.cos(heading))
        if not _clear(course, point):
            continue
        data = course.model_dump()
        data["start"] = {"x": float(point[0]), "y": float(point[1]), "heading": heading}
        try:
            return Course.model_validate(data)
        except ValidationError:
            continue
    return course
