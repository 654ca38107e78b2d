"""How steep a slope the robot's roll primitives climb, in MuJoCo.

Run: ``.venv/bin/python benchmarks/climbable_slope.py [--slopes 0 5 10 15 20] [--rolls 3]``.
For each slope (a ``[terrain]`` with no bumps: a plane rising along +x) and each of the
six resting faces, the robot starts with its heading up the slope and plays
``roll_forward`` and ``roll_backward`` ``--rolls`` times each, keeping after every roll
whichever of the two went further uphill (as a planner would). Prints, per slope, the
median and worst uphill progress per roll over the faces (m) and the share of faces
that gained at least 5 cm over the rolls: the slope beyond which the cost map should
call the ground unclimbable.
"""

from __future__ import annotations

import argparse

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.courses.schema import Course
from tensegrity_mpc.primitives import execute, load_gait_library
from tensegrity_mpc.sim import TensegritySim

PROGRESS = 0.05  # m over the rolls that counts as climbing


def hill(slope: float) -> Course:
    return Course.model_validate(
        {
            "name": "hill",
            "time_limit": 600.0,
            "bounds": [-2.0, 4.0, -2.0, 2.0],
            "start": {"x": 0.0, "y": 0.0, "heading": 0.0},
            "goal": {"x": 3.5, "y": 0.0, "radius": 0.3},
            "terrain": {"amplitude": 0.0, "slope": slope, "resolution": 0.05},
        }
    )


def climb(course: Course, face: int, rolls: int, library) -> float:
    """Uphill (+x) progress (m) of the CoM over ``rolls`` rolls from ``face``."""
    sim = TensegritySim(course, seed=0, face=face)
    observation = sim.reset()
    start = geometry.robot_center_of_mass(observation.end_caps)[0]
    for _ in range(rolls):
        saved = sim.physics_state()
        best_state, best_x = None, -np.inf
        for name in ("roll_forward", "roll_backward"):
            sim.set_physics_state(saved)
            execute(sim, name, library)
            x = geometry.robot_center_of_mass(sim.observation().end_caps)[0]
            if x > best_x:
                best_state, best_x = sim.physics_state(), x
        sim.set_physics_state(best_state)
    return float(geometry.robot_center_of_mass(sim.observation().end_caps)[0] - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slopes", type=float, nargs="+", default=[0, 2, 4, 5, 6, 7, 8, 9, 10, 12])
    parser.add_argument("--rolls", type=int, default=3)
    arguments = parser.parse_args()
    library = load_gait_library()
    print(
        f"{arguments.rolls} rolls per face, the better of roll_forward and roll_backward each time"
    )
    print(
        "| slope (deg) | median progress per roll (m) | worst face (m per roll) "
        "| faces climbing >= 5 cm |"
    )
    print("|---|---|---|---|")
    for slope in arguments.slopes:
        course = hill(slope)
        progress = np.array([climb(course, face, arguments.rolls, library) for face in range(6)])
        per_roll = progress / arguments.rolls
        climbing = int((progress >= PROGRESS).sum())
        print(
            f"| {slope:g} | {np.median(per_roll):+.3f} | {per_roll.min():+.3f} | {climbing} of 6 |"
        )


if __name__ == "__main__":
    main()
