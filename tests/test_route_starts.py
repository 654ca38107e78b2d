"""Starts along a course's route (``collect --starts route``, issue 19): the wavefront's
path from the start to the goal, and episodes that start on it facing along it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from conftest import course_text, run_cli

from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.courses.summary import distance_to_footprint
from tensegrity_mpc.data.manifest import read_manifest
from tensegrity_mpc.data.starts import (
    ROUTE_CLEARANCE,
    ROUTE_HEADING_JITTER,
    route_of,
    start_on_route,
)
from tensegrity_mpc.data.windows import TrajectoryDataset


def _wall_course(tmp_path: Path):
    path = tmp_path / "wall.toml"
    path.write_text(course_text(), encoding="utf-8")
    return load_course(str(path))


def test_the_route_descends_the_wavefront_from_the_start_to_the_goal(tmp_path):
    course = _wall_course(tmp_path)
    cost_map = CostMap.from_course(course, 0.05)
    route = cost_map.route(course.start.x, course.start.y)
    values = np.array([cost_map.value_at(x, y) for x, y in route])
    assert np.all(np.isfinite(values)) and np.all(np.diff(values) < 0)
    assert np.allclose(route[0], [course.start.x, course.start.y], atol=0.025)
    assert values[-1] == 0.0  # the goal's cell
    # Each step goes to one of the 8 neighbours.
    steps = np.abs(np.diff(route, axis=0)) / 0.05
    assert np.all(np.isclose(steps, np.round(steps))) and steps.max() <= 1.0 + 1e-9
    # The wall is in the way: the route goes round it, longer than the straight line.
    length = np.linalg.norm(np.diff(route, axis=0), axis=1).sum()
    assert length > math.hypot(course.goal.x - course.start.x, course.goal.y - course.start.y)


def test_there_is_no_route_from_a_blocked_cell(tmp_path):
    course = _wall_course(tmp_path)
    cost_map = CostMap.from_course(course, 0.05)
    wall = next(box for box in course.boxes if box.kind == "wall")
    assert cost_map.route(wall.center[0], wall.center[1]).shape == (0, 2)


def test_route_starts_lie_on_the_route_clear_and_facing_along_it():
    course = load_course("narrow_passage")
    route = route_of(course)
    rng = np.random.default_rng(0)
    starts = [start_on_route(course, rng).start for _ in range(20)]
    walls = [box for box in course.boxes if box.kind == "wall"]
    in_passage = 0
    for start in starts:
        point = np.array([start.x, start.y])
        gaps = np.linalg.norm(route - point, axis=1)
        nearest = int(np.argmin(gaps))
        assert gaps[nearest] < 0.05  # on the path (its cells are 5 cm apart)
        assert min(distance_to_footprint(point, wall) for wall in walls) >= ROUTE_CLEARANCE
        ahead = route[min(nearest + 2, len(route) - 1)] - route[max(nearest - 2, 0)]
        off = math.remainder(start.heading - math.atan2(ahead[1], ahead[0]), math.tau)
        assert abs(off) <= ROUTE_HEADING_JITTER + math.radians(25)  # the path's own turns
        in_passage += start.y > 0.5
    # A fifth of the route is the passage: draws by length put starts there.
    assert in_passage >= 4
    # The same draws give the same starts.
    again = np.random.default_rng(0)
    assert [start_on_route(course, again).start for _ in range(20)] == starts


def test_a_collection_with_route_starts_records_them(tmp_path):
    out = tmp_path / "data"
    result = run_cli(
        "collect", "--courses", "narrow_passage", "--episodes", "2", "--duration", "1",
        "--starts", "route", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert read_manifest(out).settings.starts == "route"
    course = load_course("narrow_passage")
    route, own_start = route_of(course), course.model_dump()["start"]
    for episode in TrajectoryDataset([out]).episodes:
        start = episode.course["start"]
        assert start != own_start
        assert np.linalg.norm(route - [start["x"], start["y"]], axis=1).min() < 0.05
        centre = episode.end_caps[0].mean(axis=0)
        assert math.hypot(centre[0] - start["x"], centre[1] - start["y"]) < 0.05
