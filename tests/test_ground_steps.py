"""Steps in the terrain on the cost map (control.ground_steps): measured, found, closed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import NEIGHBOURS, CostMap, wavefront
from tensegrity_mpc.control.ground_steps import (
    STEP_CLIMB_LIMIT,
    STEP_RUN,
    climbed_steps,
    may_have_steps,
    steepest_rise,
    unclimbable_moves,
)
from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import load_course, randomize_course, step_course
from tensegrity_mpc.primitives import execute, load_gait_library
from tensegrity_mpc.sim import TensegritySim

EDGE = 0.5  # m: the steps' edge in x


def cost_map(course) -> CostMap:
    return CostMap.from_settings(course, MPPIOptions(preset="tuned").settings())


def grid(xs: list[float], ys: list[float]) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)


def test_a_move_up_the_step_climbs_its_height_and_no_other_move_climbs(tmp_path: Path):
    course = step_course(0.04, EDGE, tmp_path)
    # Cells 2 cm apart around the edge, and far from it.
    xs, ys = grid([0.41, 0.43, 0.45, 0.51, 0.53, 0.55, 1.5], [0.0, 0.02])
    steps = climbed_steps(course, xs, ys, NEIGHBOURS)
    up = NEIGHBOURS.index((0, 1))  # +x: up the step
    down = NEIGHBOURS.index((0, -1))
    along = NEIGHBOURS.index((1, 0))  # +y: along the edge
    # The face rises over 2 cm ending at x = 0.5; a 2 cm move is extended at both ends to
    # STEP_RUN (10 cm), from 4 cm behind its cell to 6 cm ahead: the moves from 0.45 and
    # 0.51 see all of the face, those from 0.43 (reaching 0.49) and from 0.53 (from 0.49)
    # half of it, those from 0.41 (reaching 0.47) and 0.55 none.
    assert pytest.approx(0.10) == STEP_RUN
    assert list(steps[up, 0]) == pytest.approx([0.0, 0.02, 0.04, 0.04, 0.02, 0.0, 0.0])
    assert np.all(steps[down] <= 1e-12)  # going down climbs nothing
    assert np.all(steps[along] <= 1e-12)
    # A diagonal move up climbs it too (its 10 cm spans 7.1 cm in x: most of the face).
    assert np.all(steps[NEIGHBOURS.index((1, 1)), 0, 2:4] > STEP_CLIMB_LIMIT)


def test_a_rise_spread_wider_than_the_run_is_not_a_step(tmp_path: Path):
    """The same 4 cm, rising over 40 cm (6 degrees): within any 10 cm it rises 1 cm."""
    course = step_course(0.04, EDGE, tmp_path, face=0.4)
    xs, ys = grid(list(np.arange(0.0, 0.6, 0.02)), [0.0])
    steps = climbed_steps(course, xs, ys, NEIGHBOURS)
    # 16-bit pixels: heights to 0.04 / 65535 m.
    assert steps.max() == pytest.approx(0.04 / 0.4 * STEP_RUN, abs=1e-5)
    closed = cost_map(course).closed_moves
    assert closed is None or not closed.any()


def test_the_bound_on_the_rise_holds_and_skips_the_search_on_rough():
    """The gradient bound is an upper bound on every move's rise on the bundled rough
    courses and their training variants; on `rough` it skips the search. `rough_hill`'s
    steepest bumps rise a little over 2 cm within 10 cm: a handful of its moves close,
    and its start still reaches the goal."""
    base = load_course("rough")
    courses = [base, load_course("rough_hill")]
    courses += [randomize_course(base, np.random.default_rng(seed)) for seed in range(3)]
    for course in courses:
        xmin, xmax, ymin, ymax = course.bounds
        xs, ys = np.arange(xmin, xmax, 0.04), np.arange(ymin, ymax, 0.04)
        assert climbed_steps(course, xs, ys, NEIGHBOURS).max() <= steepest_rise(course) + 1e-9
        if not may_have_steps(course):
            assert cost_map(course).closed_moves is None
    assert not may_have_steps(base)
    assert cost_map(base).closed_moves is None
    hill = cost_map(courses[1])
    assert hill.closed_moves is not None
    assert 0 < hill.closed_moves.sum() < 0.005 * hill.closed_moves.size
    assert math.isfinite(hill.value_at(courses[1].start.x, courses[1].start.y))
    assert not may_have_steps(load_course("flat_obstacles"))  # no terrain


def test_a_short_face_that_stops_the_rolls_is_closed_and_a_longer_one_is_not(tmp_path: Path):
    """benchmarks/climbable_slope.py --faces: 2.5 and 3 cm over a 10 cm face are climbed
    from no face of the robot (3 cm rises 1.5 cm within 5 cm, so a 5 cm run left it open;
    2.5 cm was open slanting, below); 2.5 cm over 15 cm from all six (1.7 cm within 10 cm),
    2 cm over 10 cm from four."""
    for height in (0.025, 0.03):
        short = cost_map(step_course(height, EDGE, tmp_path, face=0.10))
        assert math.isinf(short.value_at(0.0, 0.0))
    for height, face in ((0.025, 0.15), (0.02, 0.10)):
        longer = cost_map(step_course(height, EDGE, tmp_path, face=face))
        assert math.isfinite(longer.value_at(0.0, 0.0))


def test_a_slanting_move_up_a_short_face_is_closed_and_one_along_it_is_not(tmp_path: Path):
    """climbable_slope.py --headings 45: the rolls climb 2.5 cm over 10 cm slanting no
    better than head-on (no face of six), yet a diagonal move rises only cos(45°) of it
    (1.8 cm) within its 10 cm: it is closed by the face's steepest rise, the move along
    the face (no rise) and the way down are not."""
    course = step_course(0.025, EDGE, tmp_path, face=0.10)
    xs, ys = grid([0.42, 0.44, 0.46], [0.0, 0.02])
    rises = climbed_steps(course, xs, ys, NEIGHBOURS)
    closed = unclimbable_moves(course, xs, ys, NEIGHBOURS)
    head_on, slanting = NEIGHBOURS.index((0, 1)), NEIGHBOURS.index((1, 1))
    assert rises[slanting, 0, 1] < STEP_CLIMB_LIMIT < rises[head_on, 0, 1]
    assert closed[head_on, 0, 1] and closed[slanting, 0, 1]
    assert closed[NEIGHBOURS.index((-1, 1)), 1, 1]
    for open_move in ((1, 0), (-1, 0), (0, -1), (1, -1), (-1, -1)):  # along it, down it
        assert not closed[NEIGHBOURS.index(open_move)].any()


def test_a_step_closes_the_way_up_and_the_wavefront_leads_round_by_the_ramp(tmp_path: Path):
    sheer = cost_map(step_course(0.04, EDGE, tmp_path))
    # The goal lies on the upper level, 3.5 m ahead: unreachable from below the step...
    assert math.isinf(sheer.value_at(0.0, 0.0))
    assert sheer.value_at(1.0, 0.0) == pytest.approx(2.5)  # ... reached straight above it
    assert not np.any(np.isinf(sheer.values[sheer.cells_of(np.array([[1.0, 0.0]]))]))
    ramp = cost_map(step_course(0.04, EDGE, tmp_path, ramp=(0.8, 1.4)))
    value = ramp.value_at(0.0, 0.0)
    assert math.isfinite(value)
    # Round by the ramp (y 0.8-1.4 m): longer than the straight 3.5 m.
    assert value > 3.5 + 2 * 0.7
    route = ramp.route(0.0, 0.0)
    crossing = route[np.argmin(np.abs(route[:, 0] - EDGE))]
    assert 0.8 <= crossing[1] <= 1.4


def test_the_measured_limit_splits_two_and_two_and_a_quarter_centimetres(tmp_path: Path):
    """Every face climbs a 2 cm step, none a 2.25 cm one (benchmarks/climbable_slope.py
    --steps): the first leaves the goal reachable straight ahead, the second cuts the start
    off."""
    exactly = cost_map(step_course(0.02, EDGE, tmp_path))
    assert math.isfinite(exactly.value_at(0.0, 0.0))
    # Its rise is 2 cm to within the 16-bit pixels and the float's last bits: none closes.
    assert exactly.closed_moves is None or not exactly.closed_moves.any()
    assert math.isinf(cost_map(step_course(0.0225, EDGE, tmp_path)).value_at(0.0, 0.0))


def test_the_way_down_a_step_stays_open(tmp_path: Path):
    """The robot drops off a step: a goal below it is reachable from above."""
    course = step_course(0.04, EDGE, tmp_path)
    course = course.model_copy(
        update={
            "start": course.start.model_copy(update={"x": 2.0}),
            "goal": course.goal.model_copy(update={"x": -1.0}),
        }
    )
    values = cost_map(course)
    # Finite, straight down the step (the smoothed face still costs as a steep slope).
    assert math.isfinite(values.value_at(2.0, 0.0))
    route = values.route(2.0, 0.0)
    assert route[:, 0].min() < EDGE - 0.2
    assert np.abs(route[:, 1]).max() < 0.3


def test_wavefront_closes_only_the_moves_named():
    """A 1 x 3 corridor, the goal at its left end: closing the robot's move from the
    middle cell to the left leaves the middle unreachable, the left end's move right
    closed changes nothing."""
    blocked = np.zeros((1, 3), dtype=bool)
    weight = np.ones((1, 3))
    closed = np.zeros((8, 1, 3), dtype=bool)
    assert list(wavefront(blocked, (0, 0), 1.0, weight, closed)[0]) == [0.0, 1.0, 2.0]
    closed[NEIGHBOURS.index((0, -1)), 0, 1] = True  # the middle cell's move left
    values = wavefront(blocked, (0, 0), 1.0, weight, closed)[0]
    assert values[0] == 0.0 and math.isinf(values[1]) and math.isinf(values[2])
    closed[:] = False
    closed[NEIGHBOURS.index((0, 1)), 0, 0] = True  # the goal cell's move right
    assert list(wavefront(blocked, (0, 0), 1.0, weight, closed)[0]) == [0.0, 1.0, 2.0]


def test_the_robot_rolls_over_a_centimetre_and_not_over_four(tmp_path: Path):
    """What STEP_CLIMB_LIMIT stands for, in MuJoCo: one face's best rolls toward a step
    0.3 m ahead (benchmarks/climbable_slope.py --steps measures all six faces)."""
    library = load_gait_library(None)

    def end_x(height: float) -> float:
        sim = TensegritySim(step_course(height, 0.3, tmp_path), seed=0, face=0)
        sim.reset()
        for _ in range(4):
            saved, best, best_x = sim.physics_state(), None, -np.inf
            for name in ("roll_forward", "roll_backward"):
                sim.set_physics_state(saved)
                execute(sim, name, library)
                x = float(geometry.robot_center_of_mass(sim.observation().end_caps)[0])
                if x > best_x:
                    best, best_x = sim.physics_state(), x
            sim.set_physics_state(best)
        return best_x

    assert 0.01 < STEP_CLIMB_LIMIT < 0.04
    assert end_x(0.01) > 0.45  # over the step, beyond its edge
    assert end_x(0.04) < 0.3  # stopped below it


def test_navigate_refuses_a_course_whose_steps_cut_the_start_off(tmp_path: Path):
    step_course(0.04, EDGE, tmp_path)  # writes the image the course file names
    image = next(tmp_path.glob("step_4cm*.png"))
    course_file = tmp_path / "walled_in.toml"
    course_file.write_text(
        f"""name = "walled_in"
time_limit = 60.0
bounds = [-2.0, 4.0, -2.0, 2.0]
start = {{ x = 0.0, y = 0.0, heading = 0.0 }}
goal = {{ x = 3.5, y = 0.0, radius = 0.3 }}
[terrain]
image = "{image.name}"
size = [6.0, 4.0]
origin = [-2.0, -2.0]
height_scale = 0.04
resolution = 0.02
""",
        encoding="utf-8",
    )
    out = tmp_path / "run"
    result = run_cli(
        "navigate",
        "--course",
        str(course_file),
        "--controller",
        "mppi",
        "--time-limit",
        "1",
        "--no-video",
        "--out",
        str(out),
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "the goal is unreachable from the start on the cost map" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()
