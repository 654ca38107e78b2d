"""Randomised training variants of the bundled courses, for data collection.

A variant of course ``NAME`` is named ``NAME_random``; each seed gives one concrete,
validated course. All walls and ceilings shift together by one random offset (so that
passages keep their width), and the goal with them (a goal inside a passage stays in it),
then each a little on its own and turns a little; ceilings rise or sink a little; the
start position is jittered and its heading drawn uniformly. The start keeps
``START_CLEARANCE`` and the goal ``GOAL_CLEARANCE`` from every wall, so that MPPI's cost
map can plan on every variant.
Ramps and floors stay where they are (moving them would open steps in the terrain).
A course with terrain (``rough``) gets new ground at every seed: its own bumps (a terrain
seed of at least ``TERRAIN_SEED_FLOOR``, never one of the bundled courses' own), an
amplitude within ``TERRAIN_AMPLITUDE`` and a slope within ``TERRAIN_SLOPE``; its variants
are training courses although ``rough`` itself is kept out of training.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from tensegrity_mpc.courses.schema import Box, Course
from tensegrity_mpc.courses.summary import distance_to_footprint

VARIANT_SUFFIX = "_random"
#: Courses with randomised variants (the paper's four training courses).
RANDOMIZED_BASES = ("flat_obstacles", "incline", "narrow_passage", "low_clearance", "rough")

COMMON_SHIFT = 0.15  # m, largest shift of all walls and ceilings together, in x and y
OWN_SHIFT = 0.02  # m, largest further shift of each wall or ceiling, in x and y
OWN_YAW = 1.0  # degrees, largest turn of a wall or ceiling about z
CEILING_RAISE = 0.015  # m, largest change of a ceiling's height
START_SHIFT = 0.1  # m, largest shift of the start position in x and y
START_CLEARANCE = 0.2  # m, least distance from the start to a wall's footprint
#: m, least distance from the goal to a wall's footprint: the MPPI cost map inflates walls
#: by the robot's footprint (0.16 m, ``control.settings.FOOTPRINT_RADIUS``), and its goal
#: cell's centre may lie up to 0.014 m (half a 2 cm cell diagonally) from the goal.
GOAL_CLEARANCE = 0.175
ANYWHERE_CLEARANCE = 0.25  # m, from walls and ceilings, for starts drawn over the bounds
ANYWHERE_MARGIN = 0.3  # m, from the bounds, for starts drawn over the bounds
MAX_ATTEMPTS = 100
TERRAIN_SEED_FLOOR = 10_000  # the bundled terrain courses use seeds below this
TERRAIN_AMPLITUDE = (0.03, 0.06)  # m, the 3-6 cm bumps
TERRAIN_SLOPE = (0.0, 8.0)  # degrees, level ground to a hill steeper than rough_hill's 7


def _jitter_box(box: Box, common: np.ndarray, rng: np.random.Generator) -> Box:
    if box.kind not in ("wall", "ceiling"):
        return box
    dx, dy = common + rng.uniform(-OWN_SHIFT, OWN_SHIFT, 2)
    dz = rng.uniform(-CEILING_RAISE, CEILING_RAISE) if box.kind == "ceiling" else 0.0
    yaw = rng.uniform(-OWN_YAW, OWN_YAW)
    x, y, z = box.center
    roll, pitch, heading = box.euler
    return box.model_copy(
        update={"center": (x + dx, y + dy, z + dz), "euler": (roll, pitch, heading + yaw)}
    )


def _start_is_clear(course: Course) -> bool:
    point = np.array([course.start.x, course.start.y])
    walls = [box for box in course.boxes if box.kind == "wall"]
    return all(distance_to_footprint(point, wall) >= START_CLEARANCE for wall in walls)


def _goal_is_clear(course: Course) -> bool:
    point = np.array([course.goal.x, course.goal.y])
    walls = [box for box in course.boxes if box.kind == "wall"]
    return all(distance_to_footprint(point, wall) >= GOAL_CLEARANCE for wall in walls)


def random_start(course: Course, rng: np.random.Generator) -> Course:
    """``course`` with its start jittered by up to ``START_SHIFT`` and a random heading.

    The start stays at least ``START_CLEARANCE`` from walls; after ``MAX_ATTEMPTS``
    failures only the heading is drawn.
    """
    for _ in range(MAX_ATTEMPTS):
        dx, dy = rng.uniform(-START_SHIFT, START_SHIFT, 2)
        heading = float(rng.uniform(-np.pi, np.pi))
        start = {"x": course.start.x + dx, "y": course.start.y + dy, "heading": heading}
        data = course.model_dump()
        data["start"] = start
        try:
            moved = Course.model_validate(data)
        except ValidationError:
            continue
        if _start_is_clear(moved):
            return moved
    heading = float(rng.uniform(-np.pi, np.pi))
    return course.model_copy(update={"start": course.start.model_copy(update={"heading": heading})})


def _clear_of_obstacles(course: Course, clearance: float) -> bool:
    point = np.array([course.start.x, course.start.y])
    blocking = [box for box in course.boxes if box.kind in ("wall", "ceiling")]
    return all(distance_to_footprint(point, box) >= clearance for box in blocking)


def start_anywhere(course: Course, rng: np.random.Generator) -> Course:
    """``course`` with a start drawn uniformly over its bounds and a random heading.

    The start keeps ``ANYWHERE_CLEARANCE`` from walls and from under ceilings (the robot
    would not fit) and ``ANYWHERE_MARGIN`` from the bounds; after ``MAX_ATTEMPTS``
    failures, ``random_start`` near the course's own start is used.
    """
    xmin, xmax, ymin, ymax = course.bounds
    for _ in range(MAX_ATTEMPTS):
        x = rng.uniform(xmin + ANYWHERE_MARGIN, xmax - ANYWHERE_MARGIN)
        y = rng.uniform(ymin + ANYWHERE_MARGIN, ymax - ANYWHERE_MARGIN)
        heading = float(rng.uniform(-np.pi, np.pi))
        data = course.model_dump()
        data["start"] = {"x": float(x), "y": float(y), "heading": heading}
        try:
            moved = Course.model_validate(data)
        except ValidationError:
            continue
        if _clear_of_obstacles(moved, ANYWHERE_CLEARANCE):
            return moved
    return random_start(course, rng)


def randomize_course(course: Course, seed: int) -> Course:
    """A validated random variant of ``course``; the same seed gives the same variant."""
    rng = np.random.default_rng(seed)
    for _ in range(MAX_ATTEMPTS):
        common = rng.uniform(-COMMON_SHIFT, COMMON_SHIFT, 2)
        boxes = tuple(_jitter_box(box, common, rng) for box in course.boxes)
        dx, dy = rng.uniform(-START_SHIFT, START_SHIFT, 2)
        start = {
            "x": course.start.x + dx,
            "y": course.start.y + dy,
            "heading": float(rng.uniform(-np.pi, np.pi)),
        }
        data = course.model_dump()
        # The goal moves with the walls, so that a goal inside a passage stays inside it.
        goal = dict(data["goal"], x=course.goal.x + common[0], y=course.goal.y + common[1])
        data.update(
            name=f"{course.name}{VARIANT_SUFFIX}",
            description=f"{course.description} (randomised, seed {seed})",
            boxes=[box.model_dump() for box in boxes],
            start=start,
            goal=goal,
        )
        if course.terrain is not None:
            data["terrain"] = dict(
                data["terrain"],
                seed=int(rng.integers(TERRAIN_SEED_FLOOR, 2**31)),
                amplitude=float(rng.uniform(*TERRAIN_AMPLITUDE)),
                slope=float(rng.uniform(*TERRAIN_SLOPE)),
            )
            data["training"] = True
        try:
            variant = Course.model_validate(data)
        except ValidationError:
            continue
        # A goal the walls' inflation covers would make every MPPI episode on the variant
        # fail at its start ("the goal is blocked on the cost map").
        if _start_is_clear(variant) and _goal_is_clear(variant):
            return variant
    raise RuntimeError(f"no valid variant of {course.name} after {MAX_ATTEMPTS} attempts")


#: ``step_course``'s bounds (m) and the pixel spacing (m) of its image: the step's face
#: spans one pixel, so it rises 2 cm across.
STEP_COURSE_BOUNDS = (-2.0, 4.0, -2.0, 2.0)
STEP_PIXEL = 0.02


def step_course(
    height: float,
    edge: float,
    folder: Path,
    ramp: tuple[float, float] | None = None,
    face: float = 0.0,
) -> Course:
    """Level ground with a step up of ``height`` (m) across the whole width at x = ``edge``
    (m), the robot at the origin facing +x (up the step), a goal 3.5 m ahead on the upper
    level: where the climbable step is measured (``benchmarks/climbable_slope.py
    --steps``) and the cost map's steps tested. The heights are a 16-bit greyscale PNG
    written (atomically) into ``folder``; with ``ramp = (y_min, y_max)`` (m) the step is
    instead a gentle ramp (4 degrees) between those y, a way up around it. ``face`` (m):
    the horizontal run over which the step rises, ending at ``edge`` (at least one pixel,
    ``STEP_PIXEL``: the face of a sheer step)."""
    import imageio.v3 as iio

    from tensegrity_mpc.io import atomic_output_path

    xmin, xmax, ymin, ymax = STEP_COURSE_BOUNDS
    columns = round((xmax - xmin) / STEP_PIXEL) + 1
    rows = round((ymax - ymin) / STEP_PIXEL) + 1
    x = xmin + STEP_PIXEL * np.arange(columns)
    y = ymin + STEP_PIXEL * np.arange(rows)
    face = max(face, STEP_PIXEL)
    rise = np.clip((x - (edge - face)) / face, 0.0, 1.0)
    level = np.broadcast_to(rise, (rows, columns)).copy()
    if ramp is not None:
        run = height / np.tan(np.radians(4.0))
        ramped = np.clip((x - (edge - run)) / run, 0.0, 1.0)
        inside = (y >= ramp[0]) & (y <= ramp[1])
        level[inside] = ramped
    # Image row 0 is the top (the highest y).
    pixels = np.round(level[::-1] * 65535).astype(np.uint16)
    folder.mkdir(parents=True, exist_ok=True)
    name = f"step_{height * 100:g}cm_face_{face * 100:g}cm"
    if ramp is not None:
        name += f"_ramp_{ramp[0]:g}_{ramp[1]:g}"
    image = folder / f"{name}.png"
    with atomic_output_path(image) as temporary:
        iio.imwrite(temporary, pixels, extension=".png")
    # The digest, as the loader records it: heightfields are cached by their spec.
    digest = hashlib.sha256(image.read_bytes()).hexdigest()
    return Course.model_validate(
        {
            "name": "step",
            "time_limit": 600.0,
            "bounds": list(STEP_COURSE_BOUNDS),
            "start": {"x": 0.0, "y": 0.0, "heading": 0.0},
            "goal": {"x": 3.5, "y": 0.0, "radius": 0.3},
            "terrain": {
                "image": str(image),
                "size": [xmax - xmin, ymax - ymin],
                "origin": [xmin, ymin],
                "height_scale": height,
                "resolution": STEP_PIXEL,
                "image_sha256": digest,
            },
        }
    )


def hill_course(slope: float, heading: float = 0.0, bumps: float = 0.0) -> Course:
    """A plane rising at ``slope`` (rad) along +x, bump-free or with ``bumps`` (m, lowest to
    highest; 0.4 m wide, as the bundled rough courses, from a training terrain seed), the
    robot at the origin facing ``heading`` (rad from +x), a goal 3.5 m uphill: where gaits
    are measured and searched for climbing (``benchmarks/climbable_slope.py``,
    ``primitives search --slope``)."""
    return Course.model_validate(
        {
            "name": "hill",
            "time_limit": 600.0,
            "bounds": [-2.0, 4.0, -2.0, 2.0],
            "start": {"x": 0.0, "y": 0.0, "heading": heading},
            "goal": {"x": 3.5, "y": 0.0, "radius": 0.3},
            "terrain": {
                "amplitude": bumps,
                "seed": TERRAIN_SEED_FLOOR,
                "feature_size": 0.4,
                "slope": float(np.degrees(slope)),
                # the bundled rough courses' sampling where there are bumps to sample
                "resolution": 0.025 if bumps > 0.0 else 0.05,
            },
        }
    )
