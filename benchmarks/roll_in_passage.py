"""How fast the roll primitive, played open loop, climbs narrow_passage's 0.40 m passage,
from each of the six resting faces (MuJoCo; no model, no MPPI).

Run: ``.venv/bin/python benchmarks/roll_in_passage.py [--heading 90] [--primitive
roll_forward] [--seconds 30]``. The robot starts at rest at (2.0, 0.7) m, in the passage,
its heading ``--heading`` degrees from +x (90: facing up the passage; -90 with
``roll_backward`` climbs it backwards); the primitive is started again whenever it ends.
Prints, per face, the climb (m), its mean speed (cm/s), where the CoM ended across the
passage and the heading at the end (degrees).
"""

from __future__ import annotations

import argparse
import math

from tensegrity_mpc import geometry
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.primitives import PrimitiveRunner
from tensegrity_mpc.sim import TensegritySim

START = (2.0, 0.7)  # m: on the passage's axis, 0.3 m into it


def climb(face: int, heading: float, primitive: str, seconds: float) -> tuple[float, float, float]:
    """(climb up the passage m, final CoM x m, final heading degrees) from ``face``."""
    course = load_course("narrow_passage")
    start = course.start.model_copy(update={"x": START[0], "y": START[1], "heading": heading})
    sim = TensegritySim(course.model_copy(update={"start": start}), seed=0, face=face)
    observation = sim.reset()
    begin = geometry.robot_center_of_mass(observation.end_caps)[1]
    runner, time = None, 0.0
    while time < seconds:
        if runner is None or runner.done:
            runner = PrimitiveRunner(primitive)
            runner.start(observation)
        observation = sim.step(runner.command(observation))
        time += sim.params.control_period
    com = geometry.robot_center_of_mass(observation.end_caps)
    return (
        float(com[1] - begin),
        float(com[0]),
        math.degrees(geometry.heading_angle(observation.end_caps)),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heading", type=float, default=90.0, help="degrees from +x")
    parser.add_argument("--primitive", default="roll_forward")
    parser.add_argument("--seconds", type=float, default=30.0)
    arguments = parser.parse_args()
    print(f"{arguments.primitive}, heading {arguments.heading:g} degrees, {arguments.seconds:g} s")
    for face in range(6):
        gained, x, heading = climb(
            face, math.radians(arguments.heading), arguments.primitive, arguments.seconds
        )
        print(
            f"face {face}: {gained:5.2f} m ({100 * gained / arguments.seconds:.1f} cm/s), "
            f"CoM x {x:.3f} m, heading {heading:.0f} degrees"
        )


if __name__ == "__main__":
    main()
