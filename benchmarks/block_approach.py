"""How low_clearance trials meet and pass the hanging block: heading and CoM height.

Run: ``.venv/bin/python benchmarks/block_approach.py RUN [RUN ...]`` (RUN: an
``experiment --out`` folder). For every low_clearance trial, from its MPPI decisions: the
mean heading off the course's axis (degrees, either rolling direction; the x axis) and the
mean CoM height (cm) in the ``WINDOW`` s after the CoM first passes ``EDGE_X``, and the
mean CoM height while it is under the block (``BLOCK_X``). Then the medians and ranges of
the heading by outcome, over all the runs given.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tensegrity_mpc.report.table import collect_results

EDGE_X = 0.85  # m, CoM x where the body's front meets the block's edge (x = 1.0 m)
WINDOW = 10.0  # s after EDGE_X over which the approach is averaged
BLOCK_X = (1.0, 1.5)  # m, the block's extent along x


def approach(result: dict) -> tuple[float, float, float] | None:
    """(heading degrees, CoM cm after the edge, CoM cm under the block), or None for a
    trial that never reached ``EDGE_X``."""
    decisions = result["decisions"]
    time = np.array([d["time"] for d in decisions])
    com = np.array([d["com"] for d in decisions])
    heading = np.degrees(np.array([d["heading"] for d in decisions]))
    off_axis = np.abs((heading + 90.0) % 180.0 - 90.0)  # to the +-x axis
    reached = np.flatnonzero(com[:, 0] > EDGE_X)
    if len(reached) == 0:
        return None
    window = (time >= time[reached[0]]) & (time <= time[reached[0]] + WINDOW)
    under = (com[:, 0] > BLOCK_X[0]) & (com[:, 0] < BLOCK_X[1])
    height_under = 100 * com[under, 2].mean() if under.any() else float("nan")
    return float(off_axis[window].mean()), float(100 * com[window, 2].mean()), height_under


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    arguments = parser.parse_args()
    by_outcome: dict[str, list[float]] = {"goal": [], "failed": []}
    print("run | seed | outcome | heading off axis, deg | CoM after the edge, cm | under, cm")
    for run in arguments.runs:
        for result in collect_results(run):
            if result["course"] != "low_clearance":
                continue
            measured = approach(result)
            outcome = "goal" if result["success"] else "failed"
            if measured is None:
                print(f"{run.name} | {result['seed']} | {outcome} | - | - | -")
                continue
            by_outcome[outcome].append(measured[0])
            print(f"{run.name} | {result['seed']} | {outcome} | {measured[0]:.0f} | "
                  f"{measured[1]:.1f} | {measured[2]:.1f}")  # fmt: skip
    for outcome, headings in by_outcome.items():
        if headings:
            print(f"{outcome}: {len(headings)} trials, heading {min(headings):.0f}-"
                  f"{max(headings):.0f} deg, median {np.median(headings):.0f}")  # fmt: skip


if __name__ == "__main__":
    main()
