"""Each primitive closed loop (the runner's PID) and as an open-loop knot plan, in MuJoCo.

Run: ``.venv/bin/python benchmarks/open_loop_primitives.py [--knot 0.5] [--seed 0]``.
From the same resting start on flat ground, prints per primitive the SE(2) effect (dx
along the start heading, dy to its left, m; dtheta, degrees) and the duration of the
closed-loop primitive and of ``primitives.plans.open_loop_plan`` on knots of ``--knot``
s (the plans MPPI's primitive proposals are made of), side by side.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.primitives import NAMES, execute, load_gait_library
from tensegrity_mpc.primitives.plans import open_loop_plan
from tensegrity_mpc.primitives.runner import gait_phases, se2_delta
from tensegrity_mpc.sim import TensegritySim

PLAN_SECONDS = 10.0  # long enough for any bundled primitive to end


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knot", type=float, default=0.5, help="s per knot")
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    course, library = load_course("flat"), load_gait_library()
    steps_per_knot = round(arguments.knot / 0.01)
    print(
        "| primitive | closed loop: dx, dy (m), dtheta (deg), s "
        f"| open loop on {arguments.knot:g} s knots |"
    )
    print("|---|---|---|")
    for name in NAMES:
        sim = TensegritySim(course, seed=arguments.seed)
        sim.reset()
        closed = execute(sim, name, library)
        sim = TensegritySim(course, seed=arguments.seed)
        observation = sim.reset()
        start = geometry.se2_pose(observation.end_caps)
        _, _, phases = gait_phases(name, observation.end_caps, library, sim.params)
        knots = round(PLAN_SECONDS / arguments.knot)
        plan = open_loop_plan(
            phases, observation.rest_lengths, knots, arguments.knot, library.tracking, sim.params
        )
        moving = np.flatnonzero(np.abs(plan).max(axis=1) > 0)
        used = int(moving[-1]) + 1 if len(moving) else 0
        for knot in plan[:used]:
            for _ in range(steps_per_knot):
                observation = sim.step(knot)
        opened = se2_delta(start, geometry.se2_pose(observation.end_caps))

        def cell(delta: np.ndarray, seconds: float) -> str:
            return f"{delta[0]:+.3f}, {delta[1]:+.3f}, {math.degrees(delta[2]):+.1f}, {seconds:.2f}"

        print(
            f"| {name} | {cell(closed.delta, closed.duration)} "
            f"| {cell(opened, used * arguments.knot)} |"
        )


if __name__ == "__main__":
    main()
