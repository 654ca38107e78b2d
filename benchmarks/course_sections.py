"""Where trials spend their time along a course: the time from entering each section to
entering the next, by the CoM's x.

Run: ``.venv/bin/python benchmarks/course_sections.py RUN [RUN ...] [--course NAME]
[--edges X ...]`` (RUN: an ``experiment --out`` folder or a ``navigate --out`` folder). By
default the sections of obstacle_course_3d: the first passage (to x = 1.3 m), the ramp up
(to 3.1), the platform with the hanging block (to 4.1), the ramp down (to 5.6), then the
final wall and the goal (to the episode's end). A section a trial never reached is left
blank, and so is every one after it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tensegrity_mpc.io import read_json_record
from tensegrity_mpc.report.table import collect_results

#: obstacle_course_3d's sections: (name, x where the next one begins, m).
COURSE_3D_EDGES = (1.3, 3.1, 4.1, 5.6)
COURSE_3D_NAMES = ("first passage", "ramp up", "platform", "ramp down", "final wall, goal")


def results(runs: list[Path], course: str) -> list[dict]:
    """Every readable result of ``course`` in the run folders (an experiment's trials, as
    the report reads them, or one ``navigate`` episode)."""
    found = []
    for run in runs:
        episode = read_json_record(run / "result.json") if (run / "result.json").exists() else None
        found += [episode] if episode is not None else collect_results(run)
    return [result for result in found if result["course"] == course]


def section_times(result: dict, edges: tuple[float, ...]) -> list[float | None]:
    """Seconds from entering each of the ``len(edges) + 1`` sections to entering the next
    (the last: to the episode's end), by the CoM's x at the decisions; None from the first
    section the trial never left."""
    times = np.array([decision["time"] for decision in result["decisions"]])
    xs = np.array([decision["com"][0] for decision in result["decisions"]])
    spent: list[float | None] = []
    entered = 0.0
    for edge in edges:
        beyond = np.flatnonzero(xs >= edge)
        if len(beyond) == 0:
            return spent + [None] * (len(edges) + 1 - len(spent))
        spent.append(float(times[beyond[0]]) - entered)
        entered = float(times[beyond[0]])
    return [*spent, float(result["time"]) - entered]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--course", default="obstacle_course_3d")
    parser.add_argument(
        "--edges",
        nargs="+",
        type=float,
        default=list(COURSE_3D_EDGES),
        help="m, the CoM x at which each section after the first begins",
    )
    args = parser.parse_args()
    edges = tuple(args.edges)
    names = (
        COURSE_3D_NAMES
        if edges == COURSE_3D_EDGES
        else (*(f"to {edge:g} m" for edge in edges), "to the end")
    )
    print("trial | outcome | " + " | ".join(names) + "  (s)")
    for result in results(args.runs, args.course):
        spent = section_times(result, edges)
        cells = ["-" if value is None else f"{value:.0f}" for value in spent]
        outcome = "goal" if result["success"] else result["end_reason"]
        trial = f"{result['controller']} {result['model_iteration']} seed {result['seed']}"
        print(f"{trial} | {outcome} | " + " | ".join(cells))


if __name__ == "__main__":
    main()
