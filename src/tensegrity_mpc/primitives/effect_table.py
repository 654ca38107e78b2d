"""The table of the primitives' SE(2) effects: its rows, their text form, JSON files.

Kept apart from the measurement (``primitives.effects``, which runs a simulator or a
model), so that planners can read a table without loading either.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class EffectStatistics:
    """Mean and standard deviation over trials. dx along the start heading, dy to its left."""

    primitive: str
    condition: str
    trials: int
    mean: tuple[float, float, float]  # m, m, rad
    std: tuple[float, float, float]
    duration_mean: float  # s
    duration_std: float

    def as_dict(self) -> dict:
        return {
            "primitive": self.primitive,
            "condition": self.condition,
            "trials": self.trials,
            "dx_mean_m": self.mean[0],
            "dy_mean_m": self.mean[1],
            "dtheta_mean_rad": self.mean[2],
            "dx_std_m": self.std[0],
            "dy_std_m": self.std[1],
            "dtheta_std_rad": self.std[2],
            "duration_mean_s": self.duration_mean,
            "duration_std_s": self.duration_std,
        }


def format_table(table: list[EffectStatistics]) -> list[str]:
    """Fixed-width lines: mean ± std of dx, dy (cm), dtheta (degrees), duration (s)."""
    lines = [
        f"{'condition':15s} {'primitive':14s} {'n':>3s} {'dx (cm)':>13s} {'dy (cm)':>13s}"
        f" {'dtheta (deg)':>14s} {'duration (s)':>13s}"
    ]
    for row in table:
        dx, dy, dtheta = row.mean
        sx, sy, stheta = row.std
        lines.append(
            f"{row.condition:15s} {row.primitive:14s} {row.trials:3d}"
            f" {100 * dx:6.1f} ± {100 * sx:4.1f} {100 * dy:6.1f} ± {100 * sy:4.1f}"
            f" {np.degrees(dtheta):7.1f} ± {np.degrees(stheta):4.1f}"
            f" {row.duration_mean:6.2f} ± {row.duration_std:4.2f}"
        )
    return lines


def save_effects_table(table: list[EffectStatistics], path) -> None:
    """Write the table as JSON (atomically)."""
    from tensegrity_mpc.io import write_json_atomic

    write_json_atomic(path, {"rows": [row.as_dict() for row in table]})


def load_effects_table(path=None) -> list[EffectStatistics]:
    """The bundled table (``data/effects.json``) or one written by ``save_effects_table``."""
    import json
    from importlib import resources

    if path is None:
        text = (
            resources.files("tensegrity_mpc.primitives.data").joinpath("effects.json").read_text()
        )
    else:
        text = Path(path).read_text(encoding="utf-8")
    rows = json.loads(text)["rows"]
    return [
        EffectStatistics(
            primitive=row["primitive"],
            condition=row["condition"],
            trials=row["trials"],
            mean=(row["dx_mean_m"], row["dy_mean_m"], row["dtheta_mean_rad"]),
            std=(row["dx_std_m"], row["dy_std_m"], row["dtheta_std_rad"]),
            duration_mean=row["duration_mean_s"],
            duration_std=row["duration_std_s"],
        )
        for row in rows
    ]
