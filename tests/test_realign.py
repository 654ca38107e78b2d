"""Hybrid MPPI with ``realign_tolerance``: after a stall release, a tighter Algorithm 1."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from conftest import assert_option_refused, hybrid_settings_recorded
from test_ceiling_turns import AlwaysMPPI

from tensegrity_mpc import geometry
from tensegrity_mpc.cli.common import mppi_settings
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.hybrid import HybridController
from tensegrity_mpc.control.recovery import StallRecovery
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim


def facing_off_the_goal(degrees: float = 25.0):
    """``flat`` (goal 2 m along +x) with the robot at rest at the start, its rolling
    direction ``degrees`` off the way to the goal (inside Algorithm 1's 45)."""
    course = load_course("flat")
    start = course.start.model_copy(update={"heading": math.radians(degrees)})
    course = course.model_copy(update={"start": start})
    observation = TensegritySim(course, seed=0, face=0).reset()
    heading = geometry.heading_vector(observation.end_caps)
    off = math.degrees(math.acos(min(1.0, abs(float(heading @ np.array([1.0, 0.0]))))))
    assert 10.0 < off < 45.0, off
    return course, observation


def test_after_a_release_the_next_decision_realigns_once():
    course, observation = facing_off_the_goal()
    cost_map = CostMap.from_course(course, 0.02)
    plain = HybridController(AlwaysMPPI(), cost_map, course)
    plain.forget_plan()
    assert plain.next_commands(observation).mode == "mppi", "off by default"
    hybrid = HybridController(AlwaysMPPI(), cost_map, course, realign_tolerance=math.radians(10.0))
    hybrid.reset(observation)
    assert hybrid.next_commands(observation).mode == "mppi", "inside alpha: MPPI"
    hybrid.forget_plan()  # what StallRecovery calls after a release
    assert hybrid.next_commands(observation).mode in ("cw", "ccw")
    hybrid.primitive = None
    assert hybrid.next_commands(observation).mode == "mppi", "one decision only"


def test_stall_recovery_releases_and_the_hybrid_then_turns():
    """Through ``StallRecovery`` with MuJoCo: a robot that MPPI leaves standing (the
    stand-in commands nothing) is released after the stall window, then turned."""
    course, observation = facing_off_the_goal()
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    settings = mppi_settings("tuned", stall_recovery=2.0, realign_tolerance=10.0)
    hybrid = HybridController(
        AlwaysMPPI(), CostMap.from_course(course, 0.02), course,
        realign_tolerance=settings.realign_tolerance,
    )  # fmt: skip
    controller = StallRecovery(hybrid, settings, sim.params.control_period)
    controller.reset(observation)
    modes = []
    while sim.time < 4.0 and "release" not in modes:
        decision = controller.next_commands(observation)
        modes.append(decision.mode)
        for command in decision.commands:
            observation = sim.step(command)
        controller.observe(observation, decision.commands[-1])
    assert "release" in modes, modes
    after = controller.next_commands(observation).mode
    assert after in ("cw", "ccw"), [*modes, after]


def test_the_realign_tolerance_reaches_the_hybrid_and_is_validated(tmp_path: Path):
    recorded = hybrid_settings_recorded(tmp_path / "run", "--realign-tolerance", "10")
    assert math.degrees(recorded["realign_tolerance"]) == 10.0
    assert_option_refused(
        tmp_path / "bad", "--realign-tolerance", "91",
        "--realign-tolerance: Input should be less than or equal to 90",
    )  # fmt: skip
