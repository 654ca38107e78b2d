"""The experiment grid: every (course, controller, trial) cell of Table I.

``tensegrity-mpc experiment --config CONFIG.toml --out runs/NAME`` runs each trial (one
``navigate`` episode, seed = the trial index) and writes its ``result.json`` the moment it
finishes, under ``runs/NAME/trials/<course>/<controller>/trial-NNN/``; a restart runs only
the trials that have no result yet. The config is copied to ``runs/NAME/experiment.toml``;
a run folder made by another config is refused.

Runs serially here (``--workers 1``); distribution on Ray is not implemented yet.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, field_validator

from tensegrity_mpc.control.navigation import MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.navigate import CONTROLLERS, run_episode
from tensegrity_mpc.io import write_text_atomic
from tensegrity_mpc.validation import parse_toml_model

ASTAR = ("astar-wavefront", "astar-reverse")
ASTAR_COURSES = ("flat_obstacles", "incline")  # as in the paper


class ExperimentConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    courses: tuple[str, ...] = (
        "flat_obstacles",
        "incline",
        "narrow_passage",
        "low_clearance",
        "obstacle_course_3d",
    )
    controllers: tuple[str, ...] = (
        "hybrid",
        "mppi",
        "astar-wavefront",
        "astar-reverse",
        "oracle-mppi",
    )
    trials: int = Field(30, ge=1, description="trials per cell (the paper: 30)")
    model: str | None = Field(None, description="GNN checkpoint; default: the bundled one")
    time_limit: float | None = Field(None, gt=0.0, description="s; caps every course's limit")
    samples: int = Field(128, ge=1, description="MPPI samples")
    primitive_effects: str = Field("model", description="A* deltas: model | table")

    @field_validator("controllers")
    @classmethod
    def _known_controllers(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [name for name in value if name not in CONTROLLERS]
        if unknown:
            raise ValueError(f"unknown controllers {', '.join(unknown)}")
        return value

    def cells(self) -> list[tuple[str, str]]:
        return [
            (course, controller)
            for course in self.courses
            for controller in self.controllers
            if not (controller in ASTAR and course not in ASTAR_COURSES)
        ]


def load_experiment_config(path: Path) -> tuple[ExperimentConfig, str]:
    if not path.is_file():
        raise UserError(f"experiment config {path}: no such file")
    text = path.read_text(encoding="utf-8")
    config = parse_toml_model(ExperimentConfig, text, f"experiment config {path}")
    for course in config.courses:
        load_course(course)  # an unknown course is refused here, with the known ones
    return config, text


def trial_folder(out: Path, course: str, controller: str, trial: int) -> Path:
    return out / "trials" / Path(course).stem / controller / f"trial-{trial:03d}"


def run_experiment(
    config_path: Path,
    out: Path,
    workers: int = 1,
    progress: Callable[[int, int, dict | None], None] | None = None,
) -> list[dict]:
    """Run every missing trial; return all results."""
    import json

    if workers != 1:
        raise UserError("only --workers 1 (serial) is implemented; Ray distribution is not yet")
    config, text = load_experiment_config(config_path)
    stored = out / "experiment.toml"
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file")
    if stored.exists() and stored.read_text(encoding="utf-8") != text:
        raise UserError(f"output {out} was made by another experiment config; use a new folder")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(stored, text)
    jobs = [
        (course, controller, trial)
        for course, controller in config.cells()
        for trial in range(config.trials)
    ]
    results = []
    for done, (course, controller, trial) in enumerate(jobs):
        folder = trial_folder(out, course, controller, trial)
        result_path = folder / "result.json"
        if result_path.exists():
            results.append(json.loads(result_path.read_text()))
        else:
            result = run_episode(
                course,
                controller,
                folder,
                model_path=Path(config.model) if config.model else None,
                seed=trial,
                time_limit=config.time_limit,
                settings=MPPISettings(samples=config.samples),
                primitive_effects=config.primitive_effects,
            )
            results.append(result)
        if progress is not None:
            progress(done + 1, len(jobs), results[-1])
    return results
