"""Which recorded episodes would ``near_goal_patience`` have changed?

``.venv/bin/python benchmarks/near_goal_stalls.py RUN [RUN ...] [--patience 20]``: for
every hybrid ``result.json`` under the given run folders, the longest time the CoM path
spent within the goal's neighbourhood (``NEIGHBOURHOOD_RADIUS`` + the goal's radius) without
the distance to the goal falling by ``NEAR_GOAL_PROGRESS``. An episode whose longest such
wait is below the patience never meets the option's rule, so with the option on it runs
exactly as it did (same seed, same decisions); one above it may change (only where its
heading is then more than Algorithm 1's tolerance off the way to the goal). The path in
``result.json`` is sampled every few tenths of a second, so the waits are that coarse.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from tensegrity_mpc.control.hybrid import NEIGHBOURHOOD_RADIUS, last_progress
from tensegrity_mpc.courses import load_course


def longest_wait(result: dict) -> float:
    """The longest near-goal wait (s) without progress along ``result``'s CoM path."""
    course = load_course(result.get("course_file") or result["course"])
    goal = np.array([course.goal.x, course.goal.y])
    path = np.array(result["path"])
    times = np.linspace(0.0, result["time"], len(path))
    distances = np.linalg.norm(path - goal, axis=1)
    near = distances < NEIGHBOURHOOD_RADIUS + course.goal.radius
    longest, last = 0.0, None
    for time, distance, is_near in zip(times, distances, near, strict=True):
        # The hybrid's own clock: progress counts everywhere, the wait only near the goal.
        last = last_progress(last, distance, time)
        if is_near:
            longest = max(longest, time - last[1])
    return longest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--patience", type=float, default=20.0, help="s")
    arguments = parser.parse_args()
    rows = []
    for run in arguments.runs:
        for path in sorted(run.rglob("result.json")):
            result = json.loads(path.read_text())
            if result.get("controller") != "hybrid":
                continue
            rows.append((path, result, longest_wait(result)))
    print(f"{'trial':70s} {'success':>7s} {'end m':>6s} {'wait s':>7s}  changed?")
    for path, result, wait in rows:
        changed = "may change" if wait >= arguments.patience else "identical"
        print(
            f"{path.parent!s:70s} {result['success']!s:>7s} "
            f"{result['final_distance_to_goal']:6.2f} {wait:7.1f}  {changed}"
        )
    touched = [row for row in rows if row[2] >= arguments.patience]
    print(
        f"{len(rows)} hybrid episodes; {len(touched)} with a near-goal wait of "
        f"{arguments.patience:g} s or more ({sum(r[1]['success'] for r in touched)} of them "
        f"successes); the longest wait {max((r[2] for r in rows), default=math.nan):.1f} s"
    )


if __name__ == "__main__":
    main()
