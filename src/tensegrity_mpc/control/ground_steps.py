"""Steps in the terrain that the robot cannot climb, for the wavefront cost map.

The ground has a step where it rises by more than ``STEP_CLIMB_LIMIT`` within a horizontal
run of ``STEP_RUN``. A move of the robot's centre from one cost-map cell to a neighbour
that climbs such a step, head-on or slanting across its face by up to ``STEP_SLANT``, is
closed on the cost map (``CostMap.from_course``): the wavefront leads around the step, by
a ramp or a gentler slope, or the cells beyond it stay unreachable. Measured, the rolls
climb a short face slanting no better than head-on, so a move must not get up a face by
taking it at 45 degrees, where the rise along the move is only ``cos(45°)`` of the face's.
The way down the same step stays open (the robot drops off a step; measured it does not
climb one), and so does a move along its face: the cost map is directed there, as its
slope weights already make it. Smooth ground closes moves only where it is steeper than the
rolls climb: a slope rises ``tan(slope) * STEP_RUN`` within the run, 2 cm at 11.3 degrees,
beyond the 9.4 degrees the rolls climb (``costmap.CLIMB_LIMIT``); gentler slopes the slope
weights price instead.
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
#: ``benchmarks/climbable_slope.py --steps 3 4 --faces 0 10 20`` and ``--steps 1.5 2 2.5
#: --faces 10 15`` (session 34): a rise over a short face stops the rolls as a sheer one
#: does: 2.5 and 3 cm over 10 cm are climbed from no face, 2 cm over 10 cm from four of
#: six, 2.5 cm over 15 cm and 3 cm over 20 cm (1.7 and 1.5 cm within 10 cm) from six and
#: four. A 10 cm run fits every row; 5 cm (sessions 33-34) left 3 cm over 10 cm open.
STEP_RUN = 0.10
#: How far (rad) off straight up a step's face a move still counts as climbing it:
#: ``climbable_slope.py --steps 2 2.5 3 --faces 10 --headings 0 45 --rolls 9`` (session
#: 35): 2.5 and 3 cm over 10 cm are climbed from no face at 45 degrees as head-on, 2 cm
#: over 10 cm from three faces of six at 45 degrees (six head-on). Beyond 45 degrees the
#: benchmark cannot tell (session 36: its 0.1 cm control fails at 60 degrees, the rolls
#: drift off a steep slant); a move at 90 degrees, along the face, climbs nothing.
STEP_SLANT = math.radians(45.0)
#: Heights (m) this close are equal: 16-bit image heights are exact to their scale /
#: 65535 (0.3 um on a 2 cm step) and bilinear sums round at the float's last bits, so a
#: step of exactly the limit is one the robot climbs.
RISE_TOLERANCE = 1e-6
#: Height samples per ``STEP_RUN`` along a move, 1.25 cm apart (the terrain is bilinear
#: between its samples, 2.5 cm apart on the bundled rough courses, 2 cm on step courses).
SAMPLES_PER_RUN = 8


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
    is skipped (``rough``: at most 1.2 cm; ``rough_hill`` and ``rough_random`` are searched)."""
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


def unclimbable_moves(
    course: Course, xs: np.ndarray, ys: np.ndarray, moves: list[tuple[int, int]]
) -> np.ndarray:
    """Which moves ``[len(moves), ny, nx]`` (bool) climb a step the robot cannot: from the
    cell's centre, ``climbed_steps``' rise along the move exceeds ``cos(STEP_SLANT)`` times
    the limit and the steepest rise at that cell, the largest along any of ``moves``
    (within 22.5 degrees of the true steepest for the eight neighbours), exceeds the limit.
    A move straight up a step's face climbs its whole rise, one at 45 degrees
    ``cos(45°)`` of it (and both close), one along the face or down it nothing."""
    rises = climbed_steps(course, xs, ys, moves)  # [moves, ny, nx] m
    steepest = rises.max(axis=0, initial=0.0)  # [ny, nx] m
    return (rises > STEP_CLIMB_LIMIT * math.cos(STEP_SLANT) + RISE_TOLERANCE) & (
        steepest > STEP_CLIMB_LIMIT + RISE_TOLERANCE
    )
