"""What the chosen plans promised and what they got: predicted against executed progress.

Run: ``.venv/bin/python benchmarks/chosen_plan_progress.py RUN [RUN ...] [--course
low_clearance] [--x-range 0.9 1.6]`` (RUN: an ``experiment --out`` folder). Every decision
records the CoM its chosen plan predicts at the next decision (``predicted_com``); for the
decisions whose CoM lies within ``--x-range`` (default: under low_clearance's hanging
block), per trial: the mean progress along x predicted for one decision interval, the
mean progress made, their correlation, and the mean CoM height reached and predicted. A
controller whose chosen plans promise more than they get is choosing the plans its model
is most wrong about; one that promises little has found nothing better.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tensegrity_mpc.report.table import collect_results


def chosen_progress(result: dict, x_range: tuple[float, float]) -> dict | None:
    """Means (cm per decision) over the decisions in ``x_range`` (m) that have a next one,
    or None if there are fewer than two."""
    decisions = result["decisions"]
    com = np.array([d["com"] for d in decisions])
    predicted = np.array([d["predicted_com"] for d in decisions])
    made, promised = com[1:, 0] - com[:-1, 0], predicted[:-1, 0] - com[:-1, 0]
    inside = (com[:-1, 0] > x_range[0]) & (com[:-1, 0] < x_range[1])
    if inside.sum() < 2:
        return None
    return {
        "decisions": int(inside.sum()),
        "predicted": float(100 * promised[inside].mean()),
        "made": float(100 * made[inside].mean()),
        "correlation": float(np.corrcoef(promised[inside], made[inside])[0, 1]),
        "height": float(100 * com[:-1][inside, 2].mean()),
        "predicted_height": float(100 * predicted[:-1][inside, 2].mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--course", default="low_clearance")
    parser.add_argument("--x-range", type=float, nargs=2, default=(0.9, 1.6), help="m")
    arguments = parser.parse_args()
    print(
        "run | seed | outcome | decisions | predicted, cm/decision | made | correlation | "
        "CoM height, cm | predicted height"
    )
    for run in arguments.runs:
        for result in collect_results(run):
            if result["course"] != arguments.course:
                continue
            outcome = "goal" if result["success"] else "failed"
            measured = chosen_progress(result, tuple(arguments.x_range))
            if measured is None:
                print(f"{run.name} | {result['seed']} | {outcome} | 0 | - | - | - | - | -")
                continue
            print(
                f"{run.name} | {result['seed']} | {outcome} | {measured['decisions']} | "
                f"{measured['predicted']:.2f} | {measured['made']:.2f} | "
                f"{measured['correlation']:.2f} | {measured['height']:.1f} | "
                f"{measured['predicted_height']:.1f}"
            )


if __name__ == "__main__":
    main()
