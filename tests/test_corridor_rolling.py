"""Hybrid MPPI with ``corridor_width``: the roll primitive where walls close in."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_option_refused, hybrid_settings_recorded
from test_ceiling_turns import AlwaysMPPI

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.hybrid import HybridController, free_width
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim

WIDTH = 0.45  # m: the 0.40 m passage is a corridor, the 0.60 m first leg is not


def in_the_passage(heading: float, y: float = 0.7):
    """narrow_passage with the robot at rest in its 0.40 m passage at (2.0, ``y``), its
    heading ``heading`` (rad; pi/2 faces up the passage, towards the goal)."""
    course = load_course("narrow_passage")
    start = course.start.model_copy(update={"x": 2.0, "y": y, "heading": heading})
    course = course.model_copy(update={"start": start})
    sim = TensegritySim(course, seed=0, face=0)
    return course, sim, sim.reset()


def test_free_width_measures_the_passage_the_first_leg_and_open_ground():
    walls = [box for box in load_course("narrow_passage").boxes if box.kind == "wall"]
    across_x, across_y = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    assert free_width(np.array([2.0, 1.2]), across_x, walls, 1.0) == pytest.approx(0.40, abs=0.02)
    assert free_width(np.array([1.0, 0.0]), across_y, walls, 1.0) == pytest.approx(0.60, abs=0.02)
    # No wall within the limit on either side: twice the limit.
    assert free_width(np.array([1.0, 0.0]), across_y, walls, 0.2) == pytest.approx(0.4)


@pytest.mark.parametrize(("heading", "roll"), [(math.pi / 2, "roll_forward"),
                                               (-math.pi / 2, "roll_backward")])  # fmt: skip
def test_in_the_passage_the_hybrid_rolls_towards_the_goal(heading, roll):
    course, _, observation = in_the_passage(heading)
    cost_map = CostMap.from_course(course, 0.02)
    assert HybridController(AlwaysMPPI(), cost_map, course).next_commands(observation).mode == (
        "mppi"
    ), "off by default: the paper's Algorithm 1"
    hybrid = HybridController(AlwaysMPPI(), cost_map, course, corridor_width=WIDTH)
    assert hybrid.next_commands(observation).mode == roll
    # The same robot in the 0.60 m first leg, facing along it: MPPI decides.
    first_leg = load_course("narrow_passage")
    sim = TensegritySim(first_leg, seed=0, face=0)
    assert HybridController(
        AlwaysMPPI(), CostMap.from_course(first_leg, 0.02), first_leg, corridor_width=WIDTH
    ).next_commands(sim.reset()).mode in ("mppi", "cw", "ccw")


def test_corridor_rolls_climb_the_passage_and_a_roll_that_gains_nothing_hands_over():
    """In MuJoCo, with a stand-in MPPI that commands nothing: 0.30 m or more up the
    passage in 15 s (measured 0.49 m in 13.7 s with the bundled MPPI); a roll that gained
    less than 2 cm gives the next decision to MPPI, and rolling resumes after it."""
    course, sim, observation = in_the_passage(math.pi / 2)
    hybrid = HybridController(
        AlwaysMPPI(), CostMap.from_course(course, 0.02), course, corridor_width=WIDTH
    )
    hybrid.reset(observation)
    start = geometry.robot_center_of_mass(observation.end_caps)[1]
    modes, time = set(), 0.0
    while time < 15.0:
        decision = hybrid.next_commands(observation)
        modes.add(decision.mode)
        for command in decision.commands:
            observation = sim.step(command)
            hybrid.observe(observation, command)
            time += sim.params.control_period
    gained = geometry.robot_center_of_mass(observation.end_caps)[1] - start
    assert gained > 0.30, gained
    assert "roll_forward" in modes
    hybrid.primitive, hybrid._roll_stalled = None, True
    _, _, resting = in_the_passage(math.pi / 2)
    assert hybrid.next_commands(resting).mode == "mppi"
    assert hybrid.next_commands(resting).mode == "roll_forward"


def test_the_corridor_width_reaches_the_hybrid_and_is_validated(tmp_path: Path):
    settings = hybrid_settings_recorded(
        tmp_path / "run", "--corridor-width", "0.45", course="narrow_passage", time_limit="1"
    )
    assert settings["corridor_width"] == 0.45
    assert_option_refused(
        tmp_path / "bad", "--corridor-width", "-1",
        "--corridor-width: Input should be greater than or equal to 0",
    )  # fmt: skip


@pytest.mark.parametrize("name", ["flat_obstacles", "obstacle_course_3d", "narrow_passage"])
def test_only_the_narrow_passage_has_a_corridor_at_the_measured_width(name):
    """At 0.45 m, corridor rolling changes nothing on the other bundled courses: no free
    cell of their cost maps (every 10 cm) is a corridor, so their episodes stay exactly
    as without it; on narrow_passage the passage is one and the first leg is not."""
    course = load_course(name)
    cost_map = CostMap.from_course(course, 0.02)
    hybrid = HybridController(AlwaysMPPI(), cost_map, course, corridor_width=WIDTH)
    xmin, xmax, ymin, ymax = course.bounds
    corridors = []
    for x in np.arange(xmin, xmax, 0.1):
        for y in np.arange(ymin, ymax, 0.1):
            if not np.isfinite(cost_map.value_at(x, y)):
                continue
            point = np.array([x, y])
            if hybrid.in_corridor(point, cost_map.descent_direction(point, hybrid.radius)):
                corridors.append((x, y))
    if name != "narrow_passage":
        assert corridors == []
    else:
        corridors = np.array(corridors)
        assert len(corridors) > 5
        assert np.all(np.abs(corridors[:, 0] - 2.0) < 0.1) and np.all(corridors[:, 1] > 0.3)
