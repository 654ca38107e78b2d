"""Where narrow_passage trials spend their time, and how fast the robot climbs the passage
at each heading error.

Run: ``.venv/bin/python benchmarks/passage_progress.py RUN [RUN ...]`` (RUN: an
``experiment --out`` folder, or a ``navigate --out`` folder). For every narrow_passage
trial: the time in the first leg (CoM x < 1.6 m), at the corner (until y > 0.5 m) and in
the passage, with the share of each spent in turn primitives; then, over the MPPI
decisions taken in the passage (0.6 m < y < 1.8 m), the CoM's speed up the passage (cm/s,
to the next decision) by the heading's angle to the passage's axis (either rolling
direction counts as aligned). Each RUN gets its own tables, headed by its folder.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

REGIONS = ("first leg", "corner", "passage")
TURN_MODES = ("cw", "ccw")
PRIMITIVE_MODES = ("cw", "ccw", "release", "roll_forward", "roll_backward")
BINS = (0, 5, 10, 15, 20, 30, 45, 90)  # degrees off the passage's axis


def results(run: Path) -> list[dict]:
    """The narrow_passage results of one run folder (an experiment's or a navigate's)."""
    paths = [run / "result.json"] if (run / "result.json").exists() else []
    paths += sorted(run.glob("trials/narrow_passage/*/*/*/result.json"))
    found = [json.loads(path.read_text()) for path in paths]
    return [result for result in found if result["course"] == "narrow_passage"]


def region_times(result: dict) -> list[tuple[float, float]]:
    """(seconds, seconds turning) in each of ``REGIONS``."""
    modes = np.array(result["modes"])
    path = np.array(result["path"])
    period = result["time"] / len(modes)
    # The path keeps every k-th point of the episode: the point nearest each step.
    points = path[np.linspace(0, len(path) - 1, len(modes)).round().astype(int)]
    region = np.where(points[:, 1] > 0.5, 2, np.where(points[:, 0] > 1.6, 1, 0))
    turning = np.isin(modes, TURN_MODES)
    return [
        (period * float(np.sum(region == r)), period * float(np.sum(turning & (region == r))))
        for r in range(len(REGIONS))
    ]


def passage_speeds(result: dict) -> tuple[np.ndarray, np.ndarray]:
    """Heading error (degrees) and speed up the passage (m/s) at each MPPI decision."""
    decisions = [d for d in result["decisions"] if d["mode"] not in PRIMITIVE_MODES]
    if len(decisions) < 2:
        return np.zeros(0), np.zeros(0)
    time = np.array([d["time"] for d in decisions])
    com = np.array([d["com"] for d in decisions])
    heading = np.array([d["heading"] for d in decisions])
    off = np.degrees(np.abs(np.mod(heading, np.pi) - np.pi / 2))  # to the +-y axis
    speed = np.diff(com[:, 1]) / np.maximum(np.diff(time), 1e-6)
    inside = (com[:-1, 1] > 0.6) & (com[:-1, 1] < 1.8)
    return off[:-1][inside], speed[inside]


def report(found: list[dict]) -> list[str]:
    """The two tables of one run's narrow_passage ``found`` results, as lines."""
    lines = ["seed  outcome  time s | " + " | ".join(f"{r} s (turning)" for r in REGIONS)]
    offs, speeds = [], []
    for result in sorted(found, key=lambda r: (r["controller"], r["seed"])):
        times = region_times(result)
        outcome = "goal" if result["success"] else "failed"
        cells = " | ".join(f"{total:5.0f} ({turning:4.0f})" for total, turning in times)
        lines.append(f"{result['seed']:4d}  {outcome:7s} {result['time']:6.0f} | {cells}")
        off, speed = passage_speeds(result)
        offs.append(off)
        speeds.append(speed)
    off, speed = np.concatenate(offs), np.concatenate(speeds)
    lines.append("\nheading off the passage's axis, degrees | MPPI decisions | speed up it, cm/s")
    for low, high in itertools.pairwise(BINS):
        chosen = (off >= low) & (off < high)
        mean = f"{100 * speed[chosen].mean():.2f}" if chosen.any() else "-"
        lines.append(f"{low:3d}-{high:<3d} | {int(chosen.sum()):5d} | {mean}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    arguments = parser.parse_args()
    # One run's tables at a time: pooled, two runs' trials of one seed read as one run's.
    for index, run in enumerate(arguments.runs):
        found = results(run)
        if not found:
            raise SystemExit(f"error: no narrow_passage result.json under {run}")
        if len(arguments.runs) > 1:
            print(("\n" if index else "") + f"== {run}")
        print("\n".join(report(found)))


if __name__ == "__main__":
    main()
