"""The GNN-MPPI data-collection loop: ``tensegrity-mpc loop --config CONFIG.toml --out DIR``.

Iteration 0 collects the motion-primitive dataset, trains the model on it and evaluates
it on the fixed held-out set. Each next iteration collects episodes with the navigation
controllers (hybrid, MPPI) driven by the previous iteration's model, retrains on every
dataset so far (from scratch, or fine-tuned from the previous model) and evaluates. Every
artefact stays under ``DIR/iteration-K/`` (``data-CONTROLLER/``, ``model/``,
``evaluation/``); ``DIR/loop.json`` says what is done. Each step resumes where it
stopped: collection skips finished episodes, training continues from ``latest.pt``, a
finished step is not redone. Serial; Ray distribution is not implemented yet.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from tensegrity_mpc import geometry
from tensegrity_mpc.control.navigation import MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.data.collect import EpisodeRunner, collect
from tensegrity_mpc.data.manifest import CollectionSettings
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import write_json_atomic, write_text_atomic
from tensegrity_mpc.model.config import load_train_config
from tensegrity_mpc.validation import parse_toml_model

LOOP_CONTROLLERS = ("hybrid", "mppi")


class LoopConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    iterations: int = Field(4, ge=1, description="the paper runs 4 (0 to 3)")
    courses: tuple[str, ...] = (
        "flat",
        "incline",
        "flat_obstacles",
        "narrow_passage",
        "low_clearance",
        "flat_obstacles_random",
        "incline_random",
        "narrow_passage_random",
        "low_clearance_random",
    )
    primitive_episodes: int = Field(90, ge=1, description="iteration 0")
    controller_episodes: int = Field(20, ge=1, description="per controller, iterations >= 1")
    controllers: tuple[str, ...] = LOOP_CONTROLLERS
    duration: float = Field(60.0, gt=0.0, description="s per episode")
    seed: int = 0
    training_config: str = Field(description="training config TOML (path)")
    fine_tune: bool = Field(False, description="start each retraining from the last model")
    heldout: str = Field(description="held-out dataset folder, the same for every iteration")
    evaluation_starts: int = Field(10, ge=1)
    mppi_samples: int = Field(128, ge=1)

    @field_validator("controllers")
    @classmethod
    def _known(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [name for name in value if name not in LOOP_CONTROLLERS]
        if unknown:
            raise ValueError(f"unknown controllers {', '.join(unknown)}; known: hybrid, mppi")
        return value


def navigation_runners() -> dict[str, EpisodeRunner]:
    """Episode runners that drive the robot with the navigation controllers."""
    from tensegrity_mpc.experiments.navigate import build_controller

    def make(name: str) -> EpisodeRunner:
        def run(sim, recorder, settings: CollectionSettings, rng: np.random.Generator) -> None:
            model = Path(settings.model) if settings.model else None
            controller = build_controller(
                name,
                sim.course,
                sim,
                model,
                int(rng.integers(2**31)),
                MPPISettings(samples=settings.mppi_samples),
            )
            observation = sim.observation()
            controller.reset(observation)
            steps = round(settings.episode_duration / sim.params.control_period)
            goal = np.array([sim.course.goal.x, sim.course.goal.y])
            while recorder.steps < steps:
                decision = controller.next_commands(observation)
                for command in decision.commands:
                    recorder.record_command(command, decision.mode)
                    observation = sim.step(command)
                    recorder.record_state()
                    controller.observe(observation, command)
                    com = geometry.robot_center_of_mass(observation.end_caps)[:2]
                    if (
                        recorder.steps >= steps
                        or np.linalg.norm(com - goal) <= sim.course.goal.radius
                        or not sim.course.inside_bounds(*com)
                    ):
                        return

        return run

    return {name: make(name) for name in LOOP_CONTROLLERS}


def load_loop_config(path: Path) -> tuple[LoopConfig, str]:
    if not path.is_file():
        raise UserError(f"loop config {path}: no such file")
    text = path.read_text(encoding="utf-8")
    config = parse_toml_model(LoopConfig, text, f"loop config {path}")
    for course in config.courses:
        if not load_course(course).training:
            raise UserError(f"loop config {path}: course {course} is kept out of training")
    load_train_config(Path(config.training_config))
    if not (Path(config.heldout) / "manifest.json").is_file():
        raise UserError(f"loop config {path}: held-out dataset {config.heldout} has no manifest")
    return config, text


def run_loop(config_path: Path, out: Path, progress: Callable[[str], None] | None = None) -> dict:
    """Run (or resume) the loop; returns the contents of ``loop.json``."""
    from tensegrity_mpc.model.evaluate import evaluate_models, write_evaluation
    from tensegrity_mpc.model.train import train

    config, text = load_loop_config(config_path)
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file")
    stored = out / "loop.toml"
    if stored.exists() and stored.read_text(encoding="utf-8") != text:
        raise UserError(f"output {out} was made by another loop config; use a new folder")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(stored, text)
    status_path = out / "loop.json"
    status = json.loads(status_path.read_text()) if status_path.exists() else {"iterations": {}}
    training = load_train_config(Path(config.training_config))
    runners = navigation_runners()
    datasets: list[Path] = []
    previous_model: Path | None = None

    def say(message: str) -> None:
        if progress is not None:
            progress(message)

    for iteration in range(config.iterations):
        folder = out / f"iteration-{iteration}"
        record = status["iterations"].setdefault(str(iteration), {})
        if iteration == 0:
            plans = [("primitives", config.primitive_episodes, None)]
        else:
            plans = [(c, config.controller_episodes, previous_model) for c in config.controllers]
        for controller, episodes, model in plans:
            data = folder / f"data-{controller}"
            say(f"iteration {iteration}: collecting with {controller}")
            collect(
                CollectionSettings(
                    controller=controller,
                    model=str(model) if model else None,
                    courses=list(config.courses),
                    episodes=episodes,
                    seed=config.seed + 1000 * iteration,
                    episode_duration=config.duration,
                    end_cap_noise=0.0,
                    rest_length_noise=0.0,
                    mppi_samples=config.mppi_samples,
                ),
                data,
                runners=runners,
            )
            datasets.append(data)
        model_folder = folder / "model"
        if not record.get("trained"):
            say(f"iteration {iteration}: training on {len(datasets)} datasets")
            initial = previous_model if (config.fine_tune and previous_model) else None
            train(
                datasets,
                training,
                model_folder,
                resume=(model_folder / "latest.pt").exists(),
                initial_checkpoint=initial,
            )
            record["trained"] = True
            record["datasets"] = [str(d) for d in datasets]
            write_json_atomic(status_path, status)
        previous_model = model_folder / "best.pt"
        if not record.get("evaluated"):
            say(f"iteration {iteration}: evaluating")
            results = evaluate_models(
                {f"iteration-{iteration}": previous_model},
                [Path(config.heldout)],
                starts=config.evaluation_starts,
            )
            write_evaluation(results, folder / "evaluation")
            overall = results["models"][f"iteration-{iteration}"]["courses"]["all"]
            record.update(evaluated=True, e_pos=overall["e_pos"], e_rot=overall["e_rot"])
            write_json_atomic(status_path, status)
    return status
