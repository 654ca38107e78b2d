"""How steep a slope the robot's roll primitives climb, in MuJoCo.

Run: ``.venv/bin/python benchmarks/climbable_slope.py [--slopes 0 5 10 15 20] [--rolls 3]
[--headings 0 45 60]``.
For each slope (a ``[terrain]`` with no bumps: a plane rising along +x) and each of the
six resting faces, the robot starts with its heading up the slope and plays
``roll_forward`` and ``roll_backward`` ``--rolls`` times each, keeping after every roll
whichever of the two went further uphill (as a planner would). Prints, per slope, the
median and worst uphill progress per roll over the faces (m) and the share of faces
that gained at least 5 cm over the rolls: the slope beyond which the cost map should
call the ground unclimbable.

``--headings`` (degrees from straight uphill) starts the robot facing across the slope
and measures progress along that heading instead, with its uphill share: whether a path
slanting up a hill (a switchback) gains what a straight climb loses. ``--per-face``
prints, instead, each face's rise per roll with ``roll_forward`` alone and with
``roll_backward`` alone (no choosing): which way of slanting up works from which face.
``--turns`` prints what each turn primitive costs on the slope: the CoM's change in x (m,
uphill positive) and the heading turned (degrees), over the six faces, heading uphill.
``--gaits`` measures another gait library (``hill``, or a file from ``primitives search
--slope``) instead of the bundled one; ``--course`` measures the rolls on a course (e.g.
``rough_hill``, heading 0 = +x, up its hill) from its start instead of on the planes.
``--steps`` (cm) measures steps instead of slopes: level ground rising by each height at
``STEP_EDGE`` ahead of the robot (``courses.step_course``), the same rolls (``--rolls``,
the better of the two each time), and prints the share of faces whose CoM ends beyond
the step: the step height beyond which the cost map blocks a climb
(``control.ground_steps.STEP_CLIMB_LIMIT``); ``--faces`` (cm) spreads each step's rise over
that horizontal run instead of one 2 cm pixel; with ``--steps``, ``--headings`` (degrees)
starts the robot facing that far off straight up the step: a slanting approach.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.courses import Course, hill_course, load_course, step_course
from tensegrity_mpc.courses.variants import STEP_PIXEL
from tensegrity_mpc.primitives import execute, load_gait_library
from tensegrity_mpc.sim import TensegritySim

PROGRESS = 0.05  # m over the rolls that counts as climbing
STEP_EDGE = 0.3  # m ahead of the robot's centre: its front end caps rest about 0.16 m ahead
BEYOND = 0.15  # m past the edge that the CoM must end to count as having climbed the step


def hill(slope: float, heading: float = 0.0) -> Course:
    """A bump-free plane rising ``slope`` degrees along +x; the robot faces ``heading``
    (rad from +x)."""
    return hill_course(np.radians(slope), heading)


def on_course(name: str, heading: float) -> Course:
    """Course ``name`` (bundled or a TOML path) with its start facing ``heading`` (rad)."""
    course = load_course(name)
    return course.model_copy(update={"start": course.start.model_copy(update={"heading": heading})})


def climb(course: Course, face: int, rolls: int, library) -> tuple[float, float, float]:
    """Progress (m) of the CoM along the start heading over ``rolls`` rolls from ``face``,
    its rise in x (uphill), and the rolling axis's turn (rad, counter-clockwise positive;
    the axis is a line, so the turn is taken within +-90 degrees)."""
    sim = TensegritySim(course, seed=0, face=face)
    observation = sim.reset()
    direction = np.array([np.cos(course.start.heading), np.sin(course.start.heading)])
    start = geometry.robot_center_of_mass(observation.end_caps)[:2]
    for _ in range(rolls):
        saved = sim.physics_state()
        best_state, best_progress = None, -np.inf
        for name in ("roll_forward", "roll_backward"):
            sim.set_physics_state(saved)
            execute(sim, name, library)
            centre = geometry.robot_center_of_mass(sim.observation().end_caps)[:2]
            progress = float((centre - start) @ direction)
            if progress > best_progress:
                best_state, best_progress = sim.physics_state(), progress
        sim.set_physics_state(best_state)
    end_caps = sim.observation().end_caps
    moved = geometry.robot_center_of_mass(end_caps)[:2] - start
    turn = float(geometry.axis_turn(observation.end_caps, end_caps))
    return float(moved @ direction), float(moved[0]), turn


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slopes", type=float, nargs="+", default=[0, 2, 4, 5, 6, 7, 8, 9, 10, 12])
    parser.add_argument("--rolls", type=int, default=3)
    parser.add_argument(
        "--headings", type=float, nargs="+", default=[0.0], help="degrees from uphill"
    )
    parser.add_argument(
        "--per-face", action="store_true", help="each face and roll alone, no choosing"
    )
    parser.add_argument("--turns", action="store_true", help="the turns' slide on each slope")
    parser.add_argument(
        "--gaits", default=None, help="bundled, hill or a gait TOML file (default: bundled)"
    )
    parser.add_argument(
        "--course",
        default=None,
        help="measure the rolls on this course (name or TOML) from its start instead of on "
        "the bump-free planes (--slopes is then ignored)",
    )
    parser.add_argument(
        "--steps", type=float, nargs="+", default=None, help="step heights (cm) instead of slopes"
    )
    parser.add_argument(
        "--faces",
        type=float,
        nargs="+",
        default=[0.0],
        help="with --steps: horizontal runs (cm) of the steps' faces (0: sheer, one 2 cm pixel)",
    )
    arguments = parser.parse_args()
    library = load_gait_library(arguments.gaits)
    if arguments.steps:
        steps(arguments, library)
        return
    if arguments.turns:
        turns(arguments, library)
        return
    if arguments.per_face:
        per_face(arguments, library)
        return
    print(
        f"{arguments.rolls} rolls per face, the better of roll_forward and roll_backward each time"
    )
    print(
        "| slope (deg) | heading from uphill (deg) | median progress per roll (m) "
        "| worst face (m per roll) | median rise per roll (m) | faces gaining >= 5 cm "
        "| median turn per roll (deg, ccw +) |"
    )
    print("|---|---|---|---|---|---|---|")
    for slope in [None] if arguments.course else arguments.slopes:
        for heading in arguments.headings:
            course = (
                hill(slope, np.radians(heading))
                if slope is not None
                else on_course(arguments.course, np.radians(heading))
            )
            results = np.array([climb(course, face, arguments.rolls, library) for face in range(6)])
            per_roll = results[:, 0] / arguments.rolls
            rise = results[:, 1] / arguments.rolls
            gaining = int((results[:, 0] >= PROGRESS).sum())
            turn = np.degrees(results[:, 2]) / arguments.rolls
            print(
                f"| {arguments.course or format(slope, 'g')} | {heading:g} "
                f"| {np.median(per_roll):+.3f} | {per_roll.min():+.3f} "
                f"| {np.median(rise):+.3f} | {gaining} of 6 | {np.median(turn):+.1f} |"
            )


def steps(arguments, library) -> None:
    """Each step height, for each face run (``--faces``) and heading (``--headings``,
    degrees from straight up the step), from each resting face: how many faces climb it."""
    print(
        f"{arguments.rolls} rolls per face, the better of roll_forward and roll_backward each "
        f"time; the step {STEP_EDGE:g} m ahead, climbed where the CoM ends {BEYOND:g} m past it"
    )
    print(
        "| step (cm) | face run (cm) | heading (deg) | faces climbing it "
        "| median CoM end x (m) | lowest CoM end x (m) |"
    )
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for run in arguments.faces:
            face_run = max(run / 100.0, STEP_PIXEL) * 100.0
            for height in arguments.steps:
                # One heightfield per step, written once; only the start's heading varies.
                level = step_course(height / 100.0, STEP_EDGE, Path(folder), face=run / 100.0)
                for heading in arguments.headings:
                    start = level.start.model_copy(update={"heading": np.radians(heading)})
                    course = level.model_copy(update={"start": start})
                    ends = np.array(
                        [climb(course, face, arguments.rolls, library)[1] for face in range(6)]
                    )
                    climbed = int((ends >= STEP_EDGE + BEYOND).sum())
                    print(
                        f"| {height:g} | {face_run:g} | {heading:g} | {climbed} of 6 "
                        f"| {np.median(ends):+.3f} | {ends.min():+.3f} |",
                        flush=True,
                    )


def turns(arguments, library) -> None:
    """Each turn once from each face, heading uphill: x change and heading turned."""
    print("| slope (deg) | turn | median x change (m) | range (m) | median turned (deg) |")
    print("|---|---|---|---|---|")
    for slope in arguments.slopes:
        course = hill(slope)
        for name in ("cw", "ccw"):
            changes, turned = [], []
            for face in range(6):
                sim = TensegritySim(course, seed=0, face=face)
                start = sim.reset().end_caps
                execute(sim, name, library)
                end = sim.observation().end_caps
                move = geometry.robot_center_of_mass(end) - geometry.robot_center_of_mass(start)
                changes.append(move[0])
                angle = geometry.heading_angle(end) - geometry.heading_angle(start)
                turned.append(np.degrees(float(geometry.wrap_angle(angle))))
            print(
                f"| {slope:g} | {name} | {np.median(changes):+.3f} | {min(changes):+.3f} to "
                f"{max(changes):+.3f} | {np.median(turned):+.1f} |"
            )


def per_face(arguments, library) -> None:
    """Rise (m in x) per roll of each face with each roll alone, for every slope and
    heading."""
    print(f"{arguments.rolls} rolls of one primitive; rise per roll (m), forward / backward")
    headings = " | ".join(f"heading {heading:g} deg" for heading in arguments.headings)
    print(f"| slope (deg) | face | {headings} |")
    print("|---" * (2 + len(arguments.headings)) + "|")
    for slope in arguments.slopes:
        for face in range(6):
            cells = []
            for heading in arguments.headings:
                course = hill(slope, np.radians(heading))
                rises = []
                for name in ("roll_forward", "roll_backward"):
                    sim = TensegritySim(course, seed=0, face=face)
                    start = geometry.robot_center_of_mass(sim.reset().end_caps)[0]
                    for _ in range(arguments.rolls):
                        execute(sim, name, library)
                    end = geometry.robot_center_of_mass(sim.observation().end_caps)[0]
                    rises.append((end - start) / arguments.rolls)
                cells.append(f"{rises[0]:+.3f} / {rises[1]:+.3f}")
            print(f"| {slope:g} | {face} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
