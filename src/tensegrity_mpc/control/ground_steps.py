"""Steps in the terrain that the robot cannot climb, for the wavefront cost map.

A move of the robot's centre from one cost-map cell to a neighbour climbs a step where the
ground rises by more than ``STEP_CLIMB_LIMIT`` within a horizontal run of ``STEP_RUN``
somewhere along it. Such a move is closed on the cost map (``CostMap.from_course``): the
wavefront leads around the step, by a ramp or a gentler slope, or the cells beyond it stay
unreachable. The way down the same step stays open (the robot drops off a step; measured
it does not climb one), so the cost map is directed there, as its slope weights already
make it. Smooth ground never closes a move: a slope rises ``tan(slope) * STEP_RUN`` within
the run, 2 cm only at 22 degrees, far beyond the 9.4 degrees the rolls climb
(``costmap.CLIMB_LIMIT``), which the slope weights price instead.
"""

from __future__ import annotations

import math

import numpy as np

from tensegrity_mpc.courses import Course

#: The highest step (m) the roll primitives climb: ``benchmarks/climbable_slope.py --steps
#: 1 2 2.1 2.2 2.25 2.5 2.75 3 4 --rolls 6`` (a sheer step, its face rising over 2 cm, 0.3 m
#: ahead; six faces, the better of roll_forward and roll_backward at each roll): every face
#: climbed 1 and 2 cm, three of six 2.1 and 2.2 cm, none 2.25 cm or more (sessions 33 and
#: 34, docs/results/rough_terrain/). A rise of more than this closes a move.
STEP_CLIMB_LIMIT = 0.02
#: The horizontal run (m) within which a rise of more than ``STEP_CLIMB_LIMIT`` is a step.
STEP_RUN = 0.05
#: Height samples per ``STEP_RUN`` along a move (the terrain is bilinear between its
#: samples, 2.5 cm apart on the bundled rough courses).
SAMPLES_PER_RUN = 4


def steepest_rise(course: Course) -> float:
    """An upper bound (m) on the ground's rise within any ``STEP_RUN`` of ``course``: its
    steepest gradient, bounded exactly from the bilinear samples (within a cell the slope
    along x lies between its two x-edges', along y between its y-edges'), times
    ``STEP_RUN``. 0 without terrain."""
    field = course.heightfield()
    if field is None:
        return 0.0
    heights = field.heights
    along_x = np.abs(np.diff(heights, axis=1))  # [rows, columns - 1]
    along_y = np.abs(np.diff(heights, axis=0))  # [rows - 1, columns]
    # Per cell, the larger of its two edges in each direction.
    slope_x = np.maximum(along_x[:-1], along_x[1:]) / field.resolution
    slope_y = np.maximum(along_y[:, :-1], along_y[:, 1:]) / field.resolution
    return float(np.sqrt(slope_x**2 + slope_y**2).max(initial=0.0)) * STEP_RUN


def may_have_steps(course: Course) -> bool:
    """Can any move on ``course`` climb a step? ``False`` when ``steepest_rise`` is at most
    ``STEP_CLIMB_LIMIT``: then no rise within the run can exceed the limit, and the search
    is skipped (the bundled rough courses: at most 1.1 cm)."""
    return steepest_rise(course) > STEP_CLIMB_LIMIT


def climbed_steps(
    course: Course, xs: np.ndarray, ys: np.ndarray, moves: list[tuple[int, int]]
) -> np.ndarray:
    """The highest step (m) ``[len(moves), ny, nx]`` that each move climbs: from the
    centre of cell (``ys[iy]``, ``xs[ix]``) to that of its neighbour ``(iy + dy, ix +
    dx)`` for each ``(dy, dx)`` of ``moves``, the largest rise of the course's ground
    within any ``STEP_RUN`` of the way (the way extended at both ends to ``STEP_RUN`` when
    it is shorter, so that a step between two cells is seen). 0 without terrain."""
    ny, nx = len(ys), len(xs)
    if course.terrain is None:
        return np.zeros((len(moves), ny, nx))
    spacing = float(xs[1] - xs[0]) if nx > 1 else float(ys[1] - ys[0]) if ny > 1 else 1.0
    grid_x, grid_y = np.meshgrid(xs, ys)
    interval = STEP_RUN / SAMPLES_PER_RUN
    steps = np.zeros((len(moves), ny, nx))
    for number, (dy, dx) in enumerate(moves):
        length = spacing * math.hypot(dy, dx)
        span = max(length, STEP_RUN)
        direction = np.array([dx, dy]) / math.hypot(dy, dx)
        start = -(span - length) / 2.0  # m along the move, from the cell's centre
        count = math.ceil(span / interval) + 1
        along = start + np.linspace(0.0, span, count)  # [count]
        heights = course.ground_height(
            grid_x[None] + along[:, None, None] * direction[0],
            grid_y[None] + along[:, None, None] * direction[1],
        )  # [count, ny, nx] m
        # A rise within the run is one between samples at most STEP_RUN apart (they lie
        # span / (count - 1) <= interval apart).
        reach = max(1, math.floor(STEP_RUN / (span / (count - 1)) + 1e-9))
        for lag in range(1, min(reach, count - 1) + 1):
            rise = (heights[lag:] - heights[:-lag]).max(axis=0)
            np.maximum(steps[number], rise, out=steps[number])
    return steps
