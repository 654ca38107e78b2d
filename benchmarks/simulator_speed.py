"""Print the simulator's real-time factor (simulated seconds per wall-clock second).

One process, one thread, no rendering. Run: ``.venv/bin/python benchmarks/simulator_speed.py``
(or ``make benchmark``). Scenarios: the robot at rest (zero commands), random commands
held for 0.5 s (rolling, slack cables, many contacts) and fresh random commands every
control period, on flat ground and on the obstacle courses.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim


def commands(kind: str, steps: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "rest":
        return np.zeros((steps, 6))
    if kind == "random each step":
        return rng.uniform(-1.0, 1.0, (steps, 6))
    held = rng.choice([-1.0, 1.0], (steps // 50 + 1, 6))
    return np.repeat(held, 50, axis=0)[:steps]


def real_time_factor(course_name: str, kind: str, seconds: float, seed: int) -> float:
    sim = TensegritySim(load_course(course_name), seed=seed)
    sim.reset()
    steps = round(seconds / sim.params.control_period)
    plan = commands(kind, steps, np.random.default_rng(seed))
    begin = time.perf_counter()
    for command in plan:
        sim.step(command)
    elapsed = time.perf_counter() - begin
    return steps * sim.params.control_period / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per scenario (seeds)")
    parser.add_argument(
        "--courses",
        nargs="+",
        default=["flat", "flat_obstacles", "incline", "low_clearance", "rough", "rough_hill"],
        help="courses to time (names or TOML paths)",
    )
    arguments = parser.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}"
    )
    print(f"{arguments.seconds:.0f} s simulated per run, {arguments.repeats} runs (seeds) each\n")
    print(f"{'course':20s} {'commands':18s} {'real-time factor (min / median / max)':>40s}")
    for course_name in arguments.courses:
        for kind in ("rest", "held 0.5 s", "random each step"):
            factors = [
                real_time_factor(course_name, kind, arguments.seconds, seed)
                for seed in range(arguments.repeats)
            ]
            low, middle, high = np.min(factors), np.median(factors), np.max(factors)
            print(f"{course_name:20s} {kind:18s} {low:20.0f} / {middle:5.0f} / {high:5.0f} x")


if __name__ == "__main__":
    main()
