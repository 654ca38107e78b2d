"""What the wavefront cost map makes of steps in the terrain (``control.ground_steps``).

Run: ``.venv/bin/python benchmarks/step_cost_map.py [--steps 1 2 3 4 6] [--faces 0 10]
[--ramp 0.8 1.4]``. For each step height (cm) and face run (cm; 0: sheer, the face rising
over one 2 cm pixel) on ``courses.step_course`` (level ground rising across the whole
width 0.5 m ahead of the robot, the goal 3.5 m ahead on the upper level), builds the cost
map as ``navigate`` does (the tuned preset's settings) and prints the moves it closes, the
start's value (m of weighted path to the goal; ``inf``: unreachable, ``navigate`` refuses
the course in one line) and the time to build it; then the same with a gentle ramp (4
degrees) across ``--ramp`` y-range (m), the way up round the step. Last, the bundled
terrain courses: their steepest rise within ``STEP_RUN`` and whether the step search runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.ground_steps import (
    STEP_CLIMB_LIMIT,
    STEP_RUN,
    may_have_steps,
    steepest_rise,
)
from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import Course, load_course, step_course

STEP_EDGE = 0.5  # m ahead of the start, as in the tests


def build(course: Course) -> tuple[CostMap, float]:
    """The cost map ``navigate`` builds for ``course`` and the seconds it took."""
    begin = time.perf_counter()
    cost_map = CostMap.from_settings(course, MPPIOptions(preset="tuned").settings())
    return cost_map, time.perf_counter() - begin


def row(label: str, course: Course) -> str:
    cost_map, seconds = build(course)
    closed = 0 if cost_map.closed_moves is None else int(cost_map.closed_moves.sum())
    value = cost_map.value_at(course.start.x, course.start.y)
    return f"{label:<28} {closed:>12} {value:>14.2f} {seconds:>10.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+", default=[1, 2, 3, 4, 6])
    parser.add_argument("--faces", type=float, nargs="+", default=[0.0])
    parser.add_argument("--ramp", type=float, nargs=2, default=[0.8, 1.4])
    arguments = parser.parse_args()
    print(f"step limit {STEP_CLIMB_LIMIT * 100:g} cm within {STEP_RUN * 100:g} cm")
    print(f"{'course':<28} {'closed moves':>12} {'start value m':>14} {'build s':>10}")
    with tempfile.TemporaryDirectory() as folder:
        for face_cm in arguments.faces:
            for height_cm in arguments.steps:
                height, face = height_cm / 100, face_cm / 100
                label = f"step {height_cm:g} cm" + (f" over {face_cm:g} cm" if face_cm else "")
                print(row(label, step_course(height, STEP_EDGE, Path(folder), face=face)))
                ramped = step_course(
                    height, STEP_EDGE, Path(folder), ramp=tuple(arguments.ramp), face=face
                )
                print(row(f"{label} + ramp", ramped))
    for name in ("rough", "rough_hill", "rough_random"):
        course = load_course(name)
        searched = "searched" if may_have_steps(course) else "search skipped"
        print(
            f"{name:<28} steepest rise within the run at most "
            f"{steepest_rise(course) * 100:.2f} cm ({searched})"
        )
        print(row(f"{name}", course))


if __name__ == "__main__":
    main()
