"""Whether two recorded trials are the same episode: the largest difference (m) between
their decisions' CoM, decision by decision, and whether they made as many decisions.

    .venv/bin/python benchmarks/same_episode.py RESULT_A.json RESULT_B.json

Each argument is a trial's ``result.json`` or a run folder (its first trial, seed order).
Used to tell a code change from a machine's floating point: the same code, model and
seed give the same episode on one machine, bit for bit (0.0 m).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def result_file(path: Path) -> Path:
    """``path`` itself if it is a file, else the first ``result.json`` under it."""
    if path.is_file():
        return path
    found = sorted(path.glob("**/result.json"))
    if not found:
        raise SystemExit(f"error: no result.json under {path}")
    return found[0]


def decision_centres(path: Path) -> np.ndarray:
    """The CoM ``[N, 3]`` (m) at each of a trial's ``N`` decisions."""
    record = json.loads(path.read_text())
    return np.array([decision["com"] for decision in record["decisions"]], dtype=float)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path)
    parser.add_argument("second", type=Path)
    arguments = parser.parse_args()
    first, second = (result_file(path) for path in (arguments.first, arguments.second))
    centres = [decision_centres(path) for path in (first, second)]
    common = min(len(item) for item in centres)
    difference = float(np.abs(centres[0][:common] - centres[1][:common]).max()) if common else 0.0
    print(f"{first}\n{second}")
    print(f"decisions: {len(centres[0])} and {len(centres[1])}")
    print(f"largest CoM difference over the first {common}: {difference:.3g} m")
    same = difference == 0.0 and len(centres[0]) == len(centres[1])
    print("the same episode" if same else "different episodes")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
