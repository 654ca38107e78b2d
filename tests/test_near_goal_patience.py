"""Hybrid MPPI with ``near_goal_patience``: near the goal MPPI decides only while it
gets closer; a robot that stays there facing across the way gets Algorithm 1's turns."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from conftest import assert_option_refused, hybrid_settings_recorded
from test_ceiling_turns import AlwaysMPPI

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.hybrid import NEAR_GOAL_PROGRESS, NEAR_GOAL_TOLERANCE, HybridController
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim

PATIENCE = 20.0  # s


def near_the_goal(distance: float = 0.5):
    """flat_obstacles with the robot at rest ``distance`` m short of its goal along x,
    facing across the way to it (heading pi/2 off the goal's direction)."""
    course = load_course("flat_obstacles")
    start = course.start.model_copy(
        update={"x": course.goal.x - distance, "y": course.goal.y, "heading": math.pi / 2}
    )
    course = course.model_copy(update={"start": start})
    sim = TensegritySim(course, seed=0, face=0)
    return course, sim.reset()


def at(observation, time: float, shift: float = 0.0):
    """``observation`` at ``time`` (s), its end caps moved ``shift`` m along x."""
    end_caps = observation.end_caps.copy()
    end_caps[:, 0] += shift
    return dataclasses.replace(observation, time=time, end_caps=end_caps)


def test_near_the_goal_mppi_decides_until_its_patience_runs_out():
    course, observation = near_the_goal()
    goal_direction = 0.0  # the goal lies along +x: the robot faces 90 degrees off it
    heading = geometry.heading_vector(observation.end_caps)
    assert abs(math.cos(math.atan2(heading[1], heading[0]) - goal_direction)) < 0.5
    cost_map = CostMap.from_course(course, 0.02)

    always = HybridController(AlwaysMPPI(), cost_map, course)
    assert [always.next_commands(at(observation, t)).mode for t in (0.0, 30.0, 300.0)] == [
        "mppi"
    ] * 3, "without patience MPPI always decides near the goal (as before the option)"

    patient = HybridController(AlwaysMPPI(), cost_map, course, near_goal_patience=PATIENCE)
    patient.reset(observation)
    assert patient.next_commands(at(observation, 0.0)).mode == "mppi"
    assert patient.next_commands(at(observation, PATIENCE - 0.5)).mode == "mppi"
    assert patient.next_commands(at(observation, PATIENCE + 0.5)).mode in ("cw", "ccw")


def test_progress_towards_the_goal_restarts_the_clock_and_leaving_does_not():
    course, observation = near_the_goal()
    hybrid = HybridController(
        AlwaysMPPI(), CostMap.from_course(course, 0.02), course, near_goal_patience=PATIENCE
    )
    hybrid.reset(observation)
    assert hybrid.next_commands(at(observation, 0.0)).mode == "mppi"
    # Closer by more than NEAR_GOAL_PROGRESS at 15 s: patient again until 35 s.
    closer = NEAR_GOAL_PROGRESS + 0.01
    assert hybrid.next_commands(at(observation, 15.0, closer)).mode == "mppi"
    assert hybrid.next_commands(at(observation, 30.0, closer)).mode == "mppi"
    # Rocking by less than NEAR_GOAL_PROGRESS is no progress.
    rocked = closer + NEAR_GOAL_PROGRESS - 0.01
    assert hybrid.next_commands(at(observation, 36.0, rocked)).mode in ("cw", "ccw")
    # Out of the goal's neighbourhood (0.6 m here) and back is no progress either.
    hybrid.primitive = None
    assert hybrid.next_commands(at(observation, 40.0, -0.5)).mode in ("cw", "ccw")
    hybrid.primitive = None
    assert hybrid.next_commands(at(observation, 41.0, closer)).mode in ("cw", "ccw")
    # A new best distance: MPPI again.
    hybrid.primitive = None
    assert hybrid.next_commands(at(observation, 42.0, 2 * closer)).mode == "mppi"


def test_the_patience_reaches_the_hybrid_and_is_validated(tmp_path: Path):
    settings = hybrid_settings_recorded(
        tmp_path / "run", "--near-goal-patience", "7.5", time_limit="1"
    )
    assert settings["near_goal_patience"] == 7.5
    paper_settings = hybrid_settings_recorded(tmp_path / "p", "--preset", "paper")
    assert paper_settings["near_goal_patience"] == 0.0, "the paper's hybrid: MPPI near the goal"
    assert_option_refused(
        tmp_path / "bad", "--near-goal-patience", "-1",
        "--near-goal-patience: Input should be greater than or equal to 0",
    )  # fmt: skip


def facing(degrees: float):
    """``near_the_goal``'s course with the robot facing ``degrees`` off the goal's
    direction, its observation, and the measured heading's angle off it (rad)."""
    course, _ = near_the_goal()
    start = course.start.model_copy(update={"heading": math.radians(degrees)})
    course = course.model_copy(update={"start": start})
    observation = TensegritySim(course, seed=0, face=0).reset()
    heading = geometry.heading_vector(observation.end_caps)
    return course, observation, abs(math.atan2(heading[1], heading[0]))


def test_once_patience_runs_out_a_wide_tolerance_still_turns_beyond_45_degrees():
    """The hill preset's Algorithm 1 turns only beyond 70 degrees (turns slide down hills).
    Near the goal that left a robot facing 60-70 degrees off the way to it to MPPI for
    good: rough_hill, terrain-aware model, seed 18, 0.35-0.5 m from the goal for the last
    420 s of 600 (docs/results/rough_terrain/README.md). Once the patience has run out,
    the turns there start beyond ``NEAR_GOAL_TOLERANCE`` (45 degrees) whatever the
    orientation tolerance; within it MPPI still decides."""
    modes = {}
    for degrees in (60, 20):
        course, observation, off = facing(degrees)
        if degrees == 60:
            assert NEAR_GOAL_TOLERANCE < off < math.radians(70.0), math.degrees(off)
        else:
            assert off < NEAR_GOAL_TOLERANCE, math.degrees(off)
        wide = HybridController(
            AlwaysMPPI(),
            CostMap.from_course(course, 0.02),
            course,
            alpha=math.radians(70.0),
            near_goal_patience=PATIENCE,
        )
        wide.reset(observation)
        modes[degrees] = [
            wide.next_commands(at(observation, t)).mode for t in (0.0, PATIENCE + 0.5)
        ]
    assert modes[60][0] == "mppi"
    assert modes[60][1] in ("cw", "ccw")
    assert modes[20] == ["mppi", "mppi"]
