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

import numpy as np

from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.primitives.effect_table import (
    EffectStatistics,
    format_table,
    load_effects_table,
    save_effects_table,
)
from tensegrity_mpc.primitives.gaits import NAMES, GaitLibrary
from tensegrity_mpc.primitives.runner import StepDynamics, execute
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

__all__ = [
    "CONDITIONS",
    "Condition",
    "EffectStatistics",
    "format_table",
    "load_effects_table",
    "measure_effects",
    "save_effects_table",
    "simulator_factory",
]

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
                        dynamics.step(rng.uniform(-1.0, 1.0, NUM_ACTUATED_CABLES))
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
