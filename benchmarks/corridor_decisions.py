"""Every decision of hybrid MPPI (bundled model, tuned preset) started inside
narrow_passage's 0.40 m passage: when it rolls, turns or plans, and the heading then.

Run: ``.venv/bin/python benchmarks/corridor_decisions.py [--seed 0] [--seconds 100]
[--corridor-width 0.45]``. The robot starts at rest at (2.0, 0.7) m facing up the
passage; one line per change of mode (every MPPI decision is a line of its own) with the
time (s), the CoM (m) and the heading (degrees from +x; 90 faces the goal). Ends at the
goal or after ``--seconds``. Shows how much each roll turns the robot and how much a
turn primitive wins back between the walls.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.cli.common import mppi_settings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.sim import TensegritySim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--corridor-width", type=float, default=0.45, help="m (0: off)")
    arguments = parser.parse_args()
    course = load_course("narrow_passage")
    start = course.start.model_copy(update={"x": 2.0, "y": 0.7, "heading": math.pi / 2})
    course = course.model_copy(update={"start": start})
    goal = np.array([course.goal.x, course.goal.y])
    sim = TensegritySim(course, seed=arguments.seed)
    settings = mppi_settings("tuned", corridor_width=arguments.corridor_width)
    controller = build_controller("hybrid", course, sim, None, arguments.seed, settings, "table")
    observation = sim.reset()
    controller.reset(observation)
    time, last = 0.0, None
    while time < arguments.seconds:
        decision = controller.next_commands(observation)
        if decision.mode != last or decision.solve_time is not None:
            com = geometry.robot_center_of_mass(observation.end_caps)
            heading = math.degrees(geometry.heading_angle(observation.end_caps))
            print(
                f"{time:6.1f} s  {decision.mode:13s} CoM ({com[0]:.3f}, {com[1]:.3f}, "
                f"{com[2]:.3f}) m  heading {heading:6.1f}"
            )
        last = decision.mode
        for command in decision.commands:
            observation = sim.step(command)
            controller.observe(observation, command)
            time += sim.params.control_period
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        if np.linalg.norm(com - goal) <= course.goal.radius:
            print(f"{time:6.1f} s  goal reached")
            break


if __name__ == "__main__":
    main()
