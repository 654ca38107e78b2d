"""Print, for every trial of experiment runs, how much of its time the robot spent in a
band of x (m) and how much of that time went to hybrid MPPI's turn primitives, with the
medians over successes and over failures.

Run: ``.venv/bin/python benchmarks/turns_near_obstacle.py RUN [RUN ...] [--course
low_clearance] [--band 0.75 1.6]`` (RUN: an ``experiment --out`` folder). The default band
is low_clearance's hanging block (x 1.0-1.5 m) widened by the robot's half width.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

TURN_MODES = ("cw", "ccw")


def trial_shares(result: dict, band: tuple[float, float]) -> tuple[float, float]:
    """(share of the episode's path points in ``band``, share of those in a turn)."""
    modes = np.array(result["modes"])
    path = np.array(result["path"])
    # The path keeps every k-th point of the episode; pick the mode at each kept point.
    at_points = modes[np.linspace(0, len(modes) - 1, len(path)).round().astype(int)]
    inside = (path[:, 0] > band[0]) & (path[:, 0] < band[1])
    turning = np.isin(at_points, TURN_MODES)
    return float(inside.mean()), float(turning[inside].mean()) if inside.any() else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--course", default="low_clearance")
    parser.add_argument("--band", nargs=2, type=float, default=(0.75, 1.6), metavar=("X0", "X1"))
    arguments = parser.parse_args()
    band = (arguments.band[0], arguments.band[1])
    by_outcome: dict[bool, list[float]] = {True: [], False: []}
    print(f"{'run':40s} seed outcome  in band  turning there")
    for run in arguments.runs:
        pattern = f"trials/{arguments.course}/*/*/*/result.json"
        for path in sorted(run.glob(pattern)):
            result = json.loads(path.read_text())
            inside, turning = trial_shares(result, band)
            by_outcome[bool(result["success"])].append(turning)
            outcome = "goal" if result["success"] else "failed"
            print(
                f"{str(run)[-40:]:40s} {result['seed']:4d} {outcome:7s} {100 * inside:7.0f} % "
                f"{100 * turning:9.0f} %"
            )
    for outcome, label in ((True, "successes"), (False, "failures")):
        values = [v for v in by_outcome[outcome] if np.isfinite(v)]
        if values:
            print(
                f"{label}: {len(values)}, median share of their time in the band spent "
                f"turning {100 * float(np.median(values)):.0f} %"
            )


if __name__ == "__main__":
    main()
