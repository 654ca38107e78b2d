"""The SE(2) effect of each primitive: mean and spread of (dx, dy, dtheta) and duration.

Measured by running primitives on any step-wise dynamics that a factory builds for a
course, a seed and a resting face: the simulator now, a learned model later (the paper's
A* baseline precomputes these "using the GNN dynamics model"). Conditions: flat ground,
and the middle of the 5 degree incline heading up, down and across the slope.

Each trial starts at rest on the given face, applies 0.2 s of random motor commands (so
that starts differ as they do in use) and then runs the primitive to completion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.primitives.gaits import NAMES, GaitLibrary
from tensegrity_mpc.primitives.runner import StepDynamics, execute

DISTURBANCE_TIME = 0.2  # s of random commands before each trial

#: A dynamics factory: (course, seed, face index) -> a dynamics at rest on that face.
DynamicsFactory = Callable[[Course, int, int], StepDynamics]


@dataclass(frozen=True)
class Condition:
    name: str
    course: str
    start: tuple[float, float, float] | None  # (x, y, heading); None keeps the course's


CONDITIONS = (
    Condition("flat", "flat", None),
    Condition("incline up", "incline", (2.0, 0.0, 0.0)),
    Condition("incline down", "incline", (3.0, 0.0, np.pi)),
    Condition("incline across", "incline", (2.5, -0.5, np.pi / 2)),
)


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


def simulator_factory(course: Course, seed: int, face: int) -> StepDynamics:
    """The MuJoCo simulator as the dynamics."""
    from tensegrity_mpc.sim import TensegritySim

    sim = TensegritySim(course, seed=seed, face=face)
    sim.reset()
    return sim


def course_for(condition: Condition) -> Course:
    course = load_course(condition.course)
    if condition.start is None:
        return course
    x, y, heading = condition.start
    return course.model_copy(
        update={"start": course.start.model_copy(update={"x": x, "y": y, "heading": heading})}
    )


def measure_effects(
    factory: DynamicsFactory = simulator_factory,
    library: GaitLibrary | None = None,
    trials_per_face: int = 1,
    faces: tuple[int, ...] = (0, 1, 2, 3, 4, 5),
    conditions: tuple[Condition, ...] = CONDITIONS,
    names: tuple[str, ...] = NAMES,
    seed: int = 0,
    progress: Callable[[], None] | None = None,
) -> list[EffectStatistics]:
    """Statistics for every (condition, primitive) over faces x trials."""
    table = []
    for condition in conditions:
        course = course_for(condition)
        for name in names:
            deltas, durations = [], []
            for face in faces:
                for trial in range(trials_per_face):
                    trial_seed = seed + 1000 * face + trial
                    dynamics = factory(course, trial_seed, face)
                    rng = np.random.default_rng(trial_seed)
                    for _ in range(round(DISTURBANCE_TIME / dynamics.params.control_period)):
                        dynamics.step(rng.uniform(-1.0, 1.0, 6))
                    result = execute(dynamics, name, library=library)
                    deltas.append(result.delta)
                    durations.append(result.duration)
                    if progress is not None:
                        progress()
            deltas = np.array(deltas)
            table.append(
                EffectStatistics(
                    primitive=name,
                    condition=condition.name,
                    trials=len(deltas),
                    mean=tuple(float(v) for v in deltas.mean(axis=0)),
                    std=tuple(float(v) for v in deltas.std(axis=0)),
                    duration_mean=float(np.mean(durations)),
                    duration_std=float(np.std(durations)),
                )
            )
    return table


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
