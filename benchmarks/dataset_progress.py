"""Where each episode of a dataset starts and ends along x: a dataset's coverage at a glance.

Run: ``.venv/bin/python benchmarks/dataset_progress.py DATASET [DATASET ...]``. Per episode:
its course, simulated time (s) and the CoM's x at the first and last observation (m).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.robot import RobotParameters


def episode_rows(dataset: TrajectoryDataset, control_period: float) -> list[tuple]:
    """(episode name, course, simulated s, first CoM x, last CoM x) per episode."""
    rows = []
    for episode in dataset.episodes:
        com_x = episode.end_caps[:, :, 0].mean(axis=1)
        seconds = episode.commands.shape[0] * control_period
        rows.append((episode.name, episode.course_name, seconds, com_x[0], com_x[-1]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path)
    arguments = parser.parse_args()
    try:
        dataset = TrajectoryDataset(arguments.datasets)
    except UserError as error:
        raise SystemExit(f"error: {error}") from None
    print("episode | course | simulated s | CoM x first, m | CoM x last, m")
    for name, course, seconds, first, last in episode_rows(
        dataset, RobotParameters().control_period
    ):
        print(f"{name} | {Path(course).stem} | {seconds:.1f} | {first:.2f} | {last:.2f}")


if __name__ == "__main__":
    main()
