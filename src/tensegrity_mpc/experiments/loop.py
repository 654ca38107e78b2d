"""The GNN-MPPI data-collection loop: ``tensegrity-mpc loop --config CONFIG.toml --out DIR``.

Iteration 0 collects the motion-primitive dataset, trains the model on it and evaluates
it on the fixed held-out set. Each next iteration collects episodes with the navigation
controllers (hybrid, MPPI) driven by the previous iteration's model, retrains on every
dataset so far (from scratch, or fine-tuned from the previous model) and evaluates: the
held-out errors, and with ``planning_states > 0`` the planning-relevant accuracy
(``experiments.planning``: how the model ranks MPPI's candidates against MuJoCo, at
states of hybrid episodes recorded once into ``DIR/planning-states/`` and reused by every
iteration). With ``initial_model`` iteration 0 collects and trains nothing: the given
checkpoint is its model (copied into ``iteration-0/model/``), and ``initial_datasets``,
trained on at every iteration, stand for its data. With ``candidate_states > 0`` each
controller dataset is followed by the planner's own candidates played from its states
(``collect-candidates``: ``data-CONTROLLER-candidates/``), given ``candidate_share`` of the
training draws; with ``selection_episodes`` a training config may choose ``best.pt`` by the
planning Spearman at their states. Every artefact stays under ``DIR/iteration-K/``
(``data-CONTROLLER/``, ``model/``, ``evaluation/``, ``planning/``); ``DIR/loop.json`` says
what is done.
Each step resumes where it stopped: collection skips finished episodes, training
continues from ``latest.pt``, a finished step is not redone. A config that differs only
by a larger ``iterations``, more ``baselines`` or its ``planning_*`` settings continues a
finished run (so a planning evaluation can be added to a loop that has none).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import ConfigDict, Field, field_validator, model_validator

from tensegrity_mpc.control.settings import (
    MPPI_OPTION_NAMES,
    MPPISettings,
    PresetName,
    prefixed_mppi_options,
)
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.data.collect import EpisodeRunner, collect
from tensegrity_mpc.data.manifest import CollectionSettings, Starts, read_manifest
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.branching import CONTROLLER as CANDIDATES_CONTROLLER
from tensegrity_mpc.experiments.branching import collect_candidates
from tensegrity_mpc.io import (
    atomic_output_path,
    read_json_record,
    write_json_atomic,
    write_text_atomic,
)
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.config import TrainConfig, load_train_config
from tensegrity_mpc.parallel import ParallelSettings, parallel_session
from tensegrity_mpc.validation import Seed, known_names, parse_toml_model, require_file

LOOP_CONTROLLERS = ("hybrid", "mppi")
#: What ``collect`` can drive episodes with besides primitives: the loop's controllers, and
#: the MuJoCo-oracle MPPI (demonstrations of what a perfect model would do, for data).
COLLECTION_CONTROLLERS = (*LOOP_CONTROLLERS, "oracle-mppi")
#: Samples of recorded history before each branched candidate (collect-candidates' default).
CANDIDATE_HISTORY = 10


class LoopConfig(prefixed_mppi_options("mppi_")):
    """A loop run: its ``mppi_preset``, ``mppi_samples``, ``mppi_horizon``, ... are
    ``MPPIOptions`` (``control.settings``) with a prefix; those left out come from
    ``mppi_preset`` (``tuned`` unless the file names ``paper``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    iterations: int = Field(4, ge=1, le=100, description="the paper runs 4 (0 to 3)")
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
    primitive_episodes: int = Field(90, ge=1, le=1_000_000, description="iteration 0")
    controller_episodes: int = Field(
        20, ge=1, le=1_000_000, description="per controller, iterations >= 1"
    )
    controllers: tuple[str, ...] = LOOP_CONTROLLERS
    duration: float = Field(60.0, gt=0.0, description="s per episode")
    starts: Starts = Field(
        "anywhere",
        description="where collection episodes start (data.manifest.CollectionSettings): "
        "anywhere over the course, at its own start so controllers meet its obstacles, or "
        "along its route to the goal so short episodes reach them",
    )
    controller_duration: float | None = Field(
        None,
        gt=0.0,
        description="s per controller episode (iterations >= 1); default: duration. "
        "Long enough for the controllers to reach a course's hard parts",
    )
    controller_starts: Starts | None = Field(
        None, description="where controller episodes start (iterations >= 1); default: starts"
    )
    controller_explore: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="chance that an MPPI decision of a controller episode (iterations >= 1) "
        "plays one of that solve's candidates instead (collect --explore; 0: off)",
    )
    candidate_states: int = Field(
        0,
        ge=0,
        le=1000,
        description="states per controller episode (iterations >= 1) at which the planner's "
        "own candidates are played in the simulator into a dataset beside the episodes' "
        "(collect-candidates, experiments.branching); 0: off",
    )
    candidates_per_state: int = Field(
        16, ge=1, le=4096, description="candidates played at each state (collect-candidates)"
    )
    candidate_samples: int = Field(
        128, ge=2, le=4096, description="candidates drawn at each state, as MPPI draws them"
    )
    candidate_preset: PresetName = Field(
        "gentle", description="whose sampler draws the candidates (an MPPI preset)"
    )
    candidate_share: float = Field(
        0.5,
        gt=0.0,
        lt=1.0,
        description="with candidate_states: the share of the training draws from the "
        "candidate datasets together (each the same share); every other dataset gets an "
        "equal share of the rest (the training config's dataset_shares, set by the loop)",
    )
    seed: Seed = 0
    training_config: str = Field(description="training config TOML (path)")
    initial_training_config: str | None = Field(
        None,
        description="training config TOML (path) of iteration 0 and of its baselines; "
        "default: training_config. With fine_tune, iteration 0 trains from scratch, so it "
        "wants the from-scratch recipe (e.g. configs/train_control.toml) while later "
        "iterations fine-tune with a shorter one",
    )
    fine_tune: bool = Field(False, description="start each retraining from the last model")
    selection_episodes: str | None = Field(
        None,
        description="controller episodes (a dataset folder) at whose states a training "
        "config with selection_metric = 'spearman' ranks MPPI's candidates to choose each "
        "model's best.pt (train --planning-episodes); not the planning states the loop "
        "judges its models on",
    )
    initial_model: str | None = Field(
        None,
        description="a checkpoint (path, or 'bundled': the package's model) that is "
        "iteration 0's model: iteration 0 then collects and trains nothing (its held-out "
        "and planning evaluations run as for any iteration), and iteration 1 drives the "
        "controllers with it; e.g. to go on improving a model made elsewhere",
    )
    initial_datasets: tuple[str, ...] = Field(
        (),
        description="dataset folders trained on at every iteration, before the loop's own "
        "(e.g. the data initial_model was trained on, so that fine-tuning does not "
        "forget it)",
    )
    heldout: str = Field(description="held-out dataset folder, the same for every iteration")
    evaluation_starts: int = Field(10, ge=1)
    baselines: tuple[str, ...] = Field(
        (),
        description="model variants also trained and evaluated on each iteration's data "
        "(e.g. flat_ground, the paper's baseline); they never drive the controllers",
    )
    planning_states: int = Field(
        0,
        ge=0,
        le=10_000,
        description="states per course at which each model's ranking of MPPI's candidates "
        "is checked against MuJoCo's (evaluate-planning); 0: off",
    )
    planning_courses: tuple[str, ...] = Field(
        ("flat_obstacles", "narrow_passage", "low_clearance", "obstacle_course_3d"),
        min_length=1,
        description="courses of the planning evaluation (held-out ones allowed: its states "
        "are never trained on)",
    )
    planning_samples: int = Field(64, ge=2, le=4096, description="candidates per state")
    planning_seconds: float = Field(
        60.0, ge=5.0, le=3600.0, description="s of hybrid episode recorded per course"
    )
    planning_starts: Starts = Field(
        "anywhere", description="where the recorded hybrid episodes start (anywhere, course, route)"
    )
    planning_preset: PresetName | None = Field(
        None,
        description="whose sampler draws the candidates and whose cost judges them; "
        "default: mppi_preset, what the loop's controllers run",
    )
    planning_seed: Seed | None = Field(
        None,
        description="seeds the candidates' draw (and the recorded episodes); default: seed",
    )
    planning_episodes: str | None = Field(
        None,
        description="a dataset of controller episodes whose states judge every model "
        "(evaluate-planning --episodes; its courses, not planning_courses), e.g. the states "
        "earlier work was judged at; default: hybrid episodes recorded once into "
        "DIR/planning-states/",
    )

    @field_validator("baselines")
    @classmethod
    def _known_variants(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        from tensegrity_mpc.model.config import VARIANTS

        return known_names(value, VARIANTS, "variants")

    @field_validator("controllers")
    @classmethod
    def _known(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        return known_names(value, LOOP_CONTROLLERS, "controllers")

    @model_validator(mode="after")
    def _candidates_fit(self) -> LoopConfig:
        if not self.candidate_states:
            return self
        if self.candidates_per_state > self.candidate_samples:
            raise ValueError(
                f"candidates_per_state ({self.candidates_per_state}) must be <= "
                f"candidate_samples ({self.candidate_samples})"
            )
        from tensegrity_mpc.control.settings import MPPIOptions
        from tensegrity_mpc.robot import RobotParameters

        horizon = MPPIOptions(preset=self.candidate_preset).settings().horizon
        needed = horizon + CANDIDATE_HISTORY * RobotParameters().control_period
        duration = self.controller_duration or self.duration
        if duration < needed:
            raise ValueError(
                f"controller episodes of {duration:g} s are too short for candidates: "
                f"{self.candidate_preset}'s {horizon:g} s horizon after "
                f"{CANDIDATE_HISTORY} samples of history needs >= {needed:g} s"
            )
        return self

    @field_validator("planning_courses")
    @classmethod
    def _loadable(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for course in value:
            load_course(course)  # a one-line error for a course that is not one
        return value


def collection_mppi_settings(settings: CollectionSettings) -> MPPISettings:
    """The MPPI settings of a dataset's MPPI-driven episodes."""
    return settings.mppi_options().settings()


def navigation_runners() -> dict[str, EpisodeRunner]:
    """Episode runners that drive the robot with the navigation controllers, through the
    same episode loop as ``navigate``; each episode ends at its duration, the goal or the
    bounds."""

    def make(name: str) -> EpisodeRunner:
        def run(sim, recorder, settings: CollectionSettings, rng: np.random.Generator) -> None:
            from tensegrity_mpc.experiments import controllers
            from tensegrity_mpc.experiments.episode import UNSTABLE, drive

            model = Path(settings.model) if settings.model else None
            controller = controllers.build_controller(
                name,
                sim.course,
                sim,
                model,
                int(rng.integers(2**31)),
                collection_mppi_settings(settings),
            )
            if settings.explore > 0:
                from tensegrity_mpc.control.exploration import Exploration

                # Drawn after the controller's seed, so that episodes without exploration
                # are those of datasets collected before it existed.
                controller = Exploration(controller, settings.explore, int(rng.integers(2**31)))
            observation = sim.observation()
            controller.reset(observation)
            steps = round(settings.episode_duration / sim.params.control_period)
            end = drive(
                sim,
                controller,
                observation,
                time_up=lambda: recorder.steps >= steps,
                before_step=lambda command, decision: recorder.record_command(
                    command, decision.mode
                ),
                after_step=lambda observation, command, decision: recorder.record_state(),
            )
            if end.reason == UNSTABLE:
                recorder.drop_unfinished_step()  # its command has no valid state after it

        return run

    return {name: make(name) for name in COLLECTION_CONTROLLERS}


def load_loop_config(path: Path) -> tuple[LoopConfig, str]:
    require_file(path, f"loop config {path}")
    text = path.read_text(encoding="utf-8")
    config = parse_toml_model(LoopConfig, text, f"loop config {path}")
    for course in config.courses:
        if not load_course(course).training:
            raise UserError(f"loop config {path}: course {course} is kept out of training")
    training = load_train_config(Path(config.training_config))
    # The loop's datasets grow with its iterations, so one fixed list of shares cannot fit.
    if training.dataset_shares is not None:
        raise UserError(
            f"loop config {path}: training_config {config.training_config} sets "
            "dataset_shares; a loop's datasets grow with its iterations, so the loop sets "
            "them (candidate_share): remove them from the training config"
        )
    recipes = {config.training_config: training}
    initial = training  # iteration 0's recipe
    if config.initial_training_config is not None:
        initial = load_train_config(Path(config.initial_training_config))
        # Fine-tuning loads iteration 0's weights into the later recipe's network.
        if config.fine_tune and initial.model != training.model:
            raise UserError(
                f"loop config {path}: initial_training_config {config.initial_training_config} "
                f"and training_config {config.training_config} describe different networks "
                "([model] tables); a fine-tuning loop needs one"
            )
        if config.initial_model is None:  # with a given model, iteration 0 trains nothing
            recipes[config.initial_training_config] = initial
    for name, recipe in recipes.items():
        if recipe.selection_metric == "spearman" and config.selection_episodes is None:
            raise UserError(
                f"loop config {path}: training config {name} chooses best.pt by the planning "
                "Spearman (selection_metric); name the episodes it ranks at "
                "(selection_episodes)"
            )
    selection = config.selection_episodes
    if selection is not None and not (Path(selection) / "manifest.json").is_file():
        raise UserError(f"loop config {path}: selection episodes {selection} have no manifest")
    judged = config.planning_episodes
    if config.planning_states and judged and not (Path(judged) / "manifest.json").is_file():
        raise UserError(f"loop config {path}: planning episodes {judged} have no manifest")
    for folder in config.initial_datasets:
        if not (Path(folder) / "manifest.json").is_file():
            raise UserError(f"loop config {path}: initial dataset {folder} has no manifest")
    if config.initial_model is not None:
        # load_model: a damaged or foreign checkpoint is refused in one line.
        _, payload = load_model(initial_model_path(config))
        given = TrainConfig.model_validate(payload["train_config"])
        if config.fine_tune and (given.model, given.variant) != (
            training.model,
            training.variant,
        ):
            raise UserError(
                f"loop config {path}: initial_model {config.initial_model} is another network "
                f"than training_config {config.training_config} describes (variant and "
                "[model] tables); a fine-tuning loop needs one"
            )
        if config.baselines and not config.initial_datasets:
            raise UserError(
                f"loop config {path}: with initial_model, the baselines of iteration 0 are "
                "trained on initial_datasets: name them"
            )
    if not (Path(config.heldout) / "manifest.json").is_file():
        raise UserError(f"loop config {path}: held-out dataset {config.heldout} has no manifest")
    check_ranking_data(config, training, initial, path)
    return config, text


def check_ranking_data(
    config: LoopConfig, training: TrainConfig, initial: TrainConfig, path: Path
) -> None:
    """A training recipe with a ranking loss needs candidates played from one state at
    every training that uses it: refused at load, not after an iteration's collection.
    ``training``: the recipe of iterations >= 1; ``initial``: iteration 0's."""
    given = any(
        read_manifest(Path(folder)).settings.controller == CANDIDATES_CONTROLLER
        for folder in config.initial_datasets
    )
    if given:
        return
    initial_name = config.initial_training_config or config.training_config
    # Iteration 0 trains on what is given: its model with the initial recipe (no
    # initial_model), or only its baselines (fine-tuned from a given model with the later
    # recipe, as _run_iterations does).
    first: tuple[str, TrainConfig] | None = None
    if config.initial_model is None:
        first = (initial_name, initial)
    elif config.baselines:
        first = (config.training_config, training) if config.fine_tune else (initial_name, initial)
    if first is not None and first[1].ranking_weight > 0:
        raise UserError(
            f"loop config {path}: training config {first[0]} has a ranking loss "
            "(ranking_weight > 0), which needs candidates played from one state, and "
            "iteration 0 trains on initial_datasets only: name a collect-candidates "
            "dataset among them"
        )
    if config.iterations < 2 or training.ranking_weight == 0:
        return
    if config.candidate_states == 0:
        raise UserError(
            f"loop config {path}: training config {config.training_config} has a ranking "
            "loss (ranking_weight > 0), which needs candidates played from one state: set "
            "candidate_states or name a collect-candidates dataset among initial_datasets"
        )
    if config.candidates_per_state < training.ranking_candidates:
        raise UserError(
            f"loop config {path}: training config {config.training_config} groups "
            f"{training.ranking_candidates} candidates per state (ranking_candidates), more "
            f"than the loop plays (candidates_per_state = {config.candidates_per_state})"
        )


def initial_model_path(config: LoopConfig) -> Path:
    """The checkpoint file of ``config.initial_model`` ('bundled': the package's model)."""
    if config.initial_model == "bundled":
        from tensegrity_mpc.model.bundled import bundled_model_path

        return bundled_model_path()
    return Path(str(config.initial_model))


def check_extension(config: LoopConfig, stored: Path, out: Path) -> None:
    """Allow a config that only raises ``iterations``, adds ``baselines`` or changes the
    ``planning_*`` settings (evaluated where not yet) to continue a run; refuse any other."""
    previous = parse_toml_model(LoopConfig, stored.read_text(encoding="utf-8"), str(stored))
    grown = {"iterations": config.iterations, "baselines": config.baselines}
    grown |= {
        name: getattr(config, name)
        for name in LoopConfig.model_fields
        if name.startswith("planning_")
    }
    same_otherwise = previous.model_copy(update=grown) == config
    if (
        not same_otherwise
        or config.iterations < previous.iterations
        or not set(previous.baselines) <= set(config.baselines)
    ):
        raise UserError(f"output {out} was made by another loop config; use a new folder")


def run_loop(
    config_path: Path,
    out: Path,
    progress: Callable[[str], None] | None = None,
    parallel: ParallelSettings | None = None,
) -> dict:
    """Run (or resume) the loop; returns the contents of ``loop.json``. Collection episodes
    run as ``parallel`` says (default: serially in this process); training is one process."""

    config, text = load_loop_config(config_path)
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file")
    stored = out / "loop.toml"
    if stored.exists() and stored.read_text(encoding="utf-8") != text:
        check_extension(config, stored, out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(stored, text)
    status_path = out / "loop.json"
    status = read_json_record(status_path) if status_path.exists() else {"iterations": {}}
    if status is None or not isinstance(status.get("iterations"), dict):
        raise UserError(
            f"loop status {status_path}: damaged (not the JSON a loop writes); move it away "
            "and restart: every step resumes from its own files"
        )
    training = load_train_config(Path(config.training_config))
    initial_training = load_train_config(
        Path(config.initial_training_config or config.training_config)
    )

    def say(message: str) -> None:
        if progress is not None:
            progress(message)

    with parallel_session(parallel or ParallelSettings(workers=1)):
        _run_iterations(config, out, initial_training, training, status, status_path, say, parallel)
    return status


def _run_iterations(
    config: LoopConfig,
    out: Path,
    initial_training: TrainConfig,
    training: TrainConfig,
    status: dict,
    status_path: Path,
    say: Callable[[str], None],
    parallel: ParallelSettings | None,
) -> None:
    runners = navigation_runners()
    given_model = initial_model_path(config) if config.initial_model is not None else None
    datasets: list[Path] = [Path(folder) for folder in config.initial_datasets]
    previous_model: Path | None = None
    previous_baselines: dict[str, Path] = {}
    for iteration in range(config.iterations):
        folder = out / f"iteration-{iteration}"
        record = status["iterations"].setdefault(str(iteration), {})
        if iteration == 0:
            plans = [] if given_model else [("primitives", config.primitive_episodes, None)]
            duration, starts, explore = config.duration, config.starts, 0.0
        else:
            plans = [(c, config.controller_episodes, previous_model) for c in config.controllers]
            duration = config.controller_duration or config.duration
            starts = config.controller_starts or config.starts
            explore = config.controller_explore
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
                    episode_duration=duration,
                    end_cap_noise=0.0,
                    rest_length_noise=0.0,
                    starts=starts,
                    explore=explore,
                    **{
                        f"mppi_{name}": getattr(config, f"mppi_{name}")
                        for name in MPPI_OPTION_NAMES
                    },
                ),
                data,
                runners=runners,
                parallel=parallel,
            )
            datasets.append(data)
        if iteration > 0 and config.candidate_states:
            for number, (controller, _, _) in enumerate(plans):
                candidates = folder / f"data-{controller}-candidates"
                say(f"iteration {iteration}: the planner's candidates at {controller}'s states")
                collect_candidates(
                    folder / f"data-{controller}",
                    candidates,
                    states=config.candidate_states,
                    candidates=config.candidates_per_state,
                    samples=config.candidate_samples,
                    preset=config.candidate_preset,
                    history=CANDIDATE_HISTORY,
                    seed=config.seed + 1000 * iteration + 500 + number,
                )
                datasets.append(candidates)
        initial = previous_model if config.fine_tune else None
        recipe = with_dataset_shares(
            initial_training if iteration == 0 else training, datasets, config.candidate_share
        )
        previous_model = _train_and_evaluate(
            f"iteration {iteration}",
            f"iteration-{iteration}",
            folder,
            recipe,
            datasets,
            initial,
            record,
            config,
            status_path,
            status,
            say,
            given=given_model if iteration == 0 else None,
        )
        _evaluate_planning(
            f"iteration {iteration}",
            f"iteration-{iteration}",
            previous_model,
            folder,
            out,
            record,
            config,
            status_path,
            status,
            say,
        )
        # A fine-tuning loop from a given model fine-tunes its baselines from it too (the
        # variants share the network's weights), with the later iterations' recipe.
        from_given = iteration == 0 and given_model is not None and config.fine_tune
        if from_given:
            recipe = with_dataset_shares(training, datasets, config.candidate_share)
        for variant in config.baselines:
            baseline_record = record.setdefault("baselines", {}).setdefault(variant, {})
            initial = previous_baselines.get(variant) if config.fine_tune else None
            if from_given:
                initial = given_model
            previous_baselines[variant] = _train_and_evaluate(
                f"iteration {iteration} baseline {variant}",
                f"iteration-{iteration}-{variant}",
                folder / f"baseline-{variant}",
                TrainConfig.model_validate({**recipe.model_dump(), "variant": variant}),
                datasets,
                initial,
                baseline_record,
                config,
                status_path,
                status,
                say,
            )
            _evaluate_planning(
                f"iteration {iteration} baseline {variant}",
                f"iteration-{iteration}-{variant}",
                previous_baselines[variant],
                folder / f"baseline-{variant}",
                out,
                baseline_record,
                config,
                status_path,
                status,
                say,
            )


def with_dataset_shares(
    training: TrainConfig, datasets: list[Path], candidate_share: float
) -> TrainConfig:
    """``training`` with the loop's ``dataset_shares`` for ``datasets``: where some are
    candidate datasets (``data-*-candidates``: 4 s episodes, whose long windows are few),
    ``candidate_share`` of the draws split evenly between them and the rest evenly between
    the others; with none, ``training`` unchanged (draws in proportion to the windows)."""
    is_candidates = [folder.name.endswith("-candidates") for folder in datasets]
    count = sum(is_candidates)
    if count == 0:
        return training
    others = len(datasets) - count
    shares = tuple(
        candidate_share / count if flag else (1.0 - candidate_share) / others
        for flag in is_candidates
    )
    return TrainConfig.model_validate({**training.model_dump(), "dataset_shares": shares})


def _selection(config: LoopConfig) -> dict:
    """``train``'s planning-selection arguments for ``config.selection_episodes``."""
    if config.selection_episodes is None:
        return {}
    from tensegrity_mpc.experiments.planning import PlanningSelection

    return {
        "planning_episodes": Path(config.selection_episodes),
        "planning_score": PlanningSelection,
    }


def _train_and_evaluate(
    title: str,
    label: str,
    folder: Path,
    training: TrainConfig,
    datasets: list[Path],
    initial: Path | None,
    record: dict,
    config: LoopConfig,
    status_path: Path,
    status: dict,
    say: Callable[[str], None],
    given: Path | None = None,
) -> Path:
    """Train ``folder/model`` on ``datasets`` (resumably), evaluate it on the held-out set
    into ``folder/evaluation``, note both in ``record``; the model's ``best.pt``. A
    ``given`` checkpoint is copied there instead of training one (``initial_model``)."""
    from tensegrity_mpc.model.evaluate import evaluate_models, write_evaluation
    from tensegrity_mpc.model.train import train

    model_folder = folder / "model"
    if given is not None and not record.get("trained"):
        say(f"{title}: the given model {given}")
        model_folder.mkdir(parents=True, exist_ok=True)
        with atomic_output_path(model_folder / "best.pt") as temporary:
            shutil.copyfile(given, temporary)
        record.update(trained=True, given=str(given), datasets=[str(d) for d in datasets])
        write_json_atomic(status_path, status)
    if not record.get("trained"):
        say(f"{title}: training on {len(datasets)} datasets")
        train(
            datasets,
            training,
            model_folder,
            resume=(model_folder / "latest.pt").exists(),
            initial_checkpoint=initial,
            **_selection(config),
        )
        record["trained"] = True
        record["datasets"] = [str(d) for d in datasets]
        write_json_atomic(status_path, status)
    best = model_folder / "best.pt"
    if not record.get("evaluated"):
        say(f"{title}: evaluating")
        results = evaluate_models(
            {label: best}, [Path(config.heldout)], starts=config.evaluation_starts
        )
        write_evaluation(results, folder / "evaluation")
        overall = results["models"][label]["courses"]["all"]
        record.update(evaluated=True, e_pos=overall["e_pos"], e_rot=overall["e_rot"])
        write_json_atomic(status_path, status)
    return best


def _evaluate_planning(
    title: str,
    label: str,
    model: Path,
    folder: Path,
    out: Path,
    record: dict,
    config: LoopConfig,
    status_path: Path,
    status: dict,
    say: Callable[[str], None],
) -> None:
    """With ``config.planning_states``: the planning-relevant accuracy of ``model`` into
    ``folder/planning``, its medians per course in ``record["planning"]``."""
    used = planning_settings(config)
    # Re-judged when the planning settings changed (a continued run: check_extension); a
    # record from before the settings were recorded is kept.
    if not config.planning_states or (
        "planning" in record and record.get("planning_settings", used) == used
    ):
        return
    from tensegrity_mpc.experiments.planning import (
        checkpoint_factory,
        evaluate_planning,
        record_states,
        write_planning,
    )

    say(f"{title}: planning-relevant accuracy")
    if config.planning_episodes is not None:
        states = Path(config.planning_episodes)
    else:
        states = record_states(
            list(config.planning_courses),
            out / "planning-states",
            config.planning_seconds,
            used["seed"],
            starts=config.planning_starts,
        )
    results = evaluate_planning(
        {label: checkpoint_factory(model, config.planning_samples)},
        states,
        states=config.planning_states,
        samples=config.planning_samples,
        seed=used["seed"],
        preset=used["preset"],
    )
    write_planning(results, folder / "planning")
    record["planning"] = results["models"][label]
    record["planning_settings"] = used
    write_json_atomic(status_path, status)


def planning_settings(config: LoopConfig) -> dict:
    """What a planning evaluation of ``config`` depends on (recorded with its results)."""
    return {
        "states": config.planning_states,
        "samples": config.planning_samples,
        "preset": config.planning_preset or config.mppi_preset,
        "episodes": config.planning_episodes,
        "courses": list(config.planning_courses),
        "seconds": config.planning_seconds,
        "starts": config.planning_starts,
        "seed": config.seed if config.planning_seed is None else config.planning_seed,
    }
