"""The experiment grid: every (course, controller, model iteration, trial) cell of Table I.

``tensegrity-mpc experiment --config CONFIG.toml --out runs/NAME`` runs each trial (one
``navigate`` episode, seed = ``seed`` + the trial index) and writes its ``result.json`` the
moment it finishes, under ``runs/NAME/trials/<course>/<controller>/<model>/trial-NNN/``;
a restart runs only the trials that have no result yet. Several processes (on one machine or
on machines sharing the folder) may work on one run folder at once: each trial is locked
while it runs (``trial-NNN.lock`` beside its folder) and a process skips the trials another
one holds or has finished. The models are the iterations of a
loop run (``loop = "runs/LOOP"``: ``iteration-K``), one checkpoint (``model``: ``model``),
or the bundled model (``bundled``); the MuJoCo oracle uses no model (``oracle``), so its
trials are run once. The config is copied to ``runs/NAME/experiment.toml``; a run folder
made by another config is refused. Trials run in parallel on Ray (``parallel``), or
serially with ``--workers 1``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Literal

from pydantic import ConfigDict, Field, ValidationError, field_validator, model_validator

from tensegrity_mpc.control.settings import (
    HYBRID_CONTROLLERS,
    HYBRID_ONLY_SETTINGS,
    MPPI_OPTION_NAMES,
    ORACLE_CONTROLLERS,
    MPPIOptions,
    MPPISettings,
    default_preset,
)
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.controllers import CONTROLLERS
from tensegrity_mpc.experiments.navigate import run_episode
from tensegrity_mpc.io import read_json_record, set_aside, write_text_atomic
from tensegrity_mpc.parallel import ParallelSettings, run_tasks
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.validation import SEED_LIMIT, Seed, known_names, parse_toml_model, require_file

ASTAR = ("astar-wavefront", "astar-reverse")
ASTAR_COURSES = ("flat_obstacles", "incline")  # as in the paper


class ExperimentConfig(MPPIOptions):
    """A grid of navigation trials; its ``MPPIOptions`` (``preset``, ``samples``,
    ``horizon``, ...) are what every MPPI-based trial runs with. Options the file leaves
    out come from its ``preset``, or, where it names none, from each controller's own
    default preset (``control.settings.default_preset``: ``gentle`` for ``mppi`` and
    ``oracle-mppi``, ``tuned`` for ``hybrid``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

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
    trials: int = Field(30, ge=1, le=10_000, description="trials per cell (the paper: 30)")
    model: str | None = Field(None, description="one GNN checkpoint; default: the bundled one")
    loop: str | None = Field(None, description="a loop run folder: its iterations' models")
    iterations: tuple[int, ...] | None = Field(
        None, description="which loop iterations (default: every trained one)"
    )
    seed: Seed = Field(0, description="trial k runs with seed + k")
    videos: bool = Field(
        False, description="record trial 0 of each course and controller (last model) as MP4"
    )
    time_limit: float | None = Field(None, gt=0.0, description="s; caps every course's limit")
    primitive_effects: str = Field("model", description="A* deltas: model | table")
    start_faces: Literal["seeded", "cycle"] = Field(
        "seeded",
        description="seeded: trial k's seed picks its resting face (seeds 0-4 pick faces "
        "5, 2, 5, 4, 4); cycle: trial k starts on face k mod 6, so that a deterministic "
        "controller (A*) meets a different start in each of up to 6 trials",
    )

    @field_validator("controllers")
    @classmethod
    def _known_controllers(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        return known_names(value, tuple(CONTROLLERS), "controllers")

    @model_validator(mode="before")
    @classmethod
    def _from_preset(cls, data: object) -> object:
        # Overrides MPPIOptions': options are filled from a preset per controller, in
        # mppi_settings; here only what the file gives is kept (``model_fields_set``).
        return data

    def mppi_settings(self, controller: str | None = None) -> MPPISettings:
        """The MPPI settings the trials of ``controller`` run with: the file's options, the
        rest from its ``preset`` or else ``controller``'s default preset."""
        given = {name: getattr(self, name) for name in MPPI_OPTION_NAMES}
        given = {name: value for name, value in given.items() if name in self.model_fields_set}
        given.setdefault("preset", default_preset(controller))
        return MPPIOptions(**given).settings()

    def settings(self) -> MPPISettings:
        """``mppi_settings()`` (the options here are not filled from a preset: the inherited
        ``settings`` would read the unfilled ones)."""
        return self.mppi_settings()

    @model_validator(mode="after")
    def _one_model_source(self) -> ExperimentConfig:
        if self.model is not None and self.loop is not None:
            raise ValueError("give either model or loop, not both")
        if self.iterations is not None and self.loop is None:
            raise ValueError("iterations needs a loop run folder (loop = ...)")
        if self.seed + self.trials > SEED_LIMIT:
            raise ValueError("seed + trials must be <= 2**32 (trial k runs with seed + k)")
        for controller in self.controllers:  # each controller's options, checked up front
            try:
                self.mppi_settings(controller)
            except ValidationError as error:
                message = error.errors()[0]["msg"].removeprefix("Value error, ")
                raise ValueError(f"{controller}: {message}") from None
        return self

    def cells(self) -> list[tuple[str, str]]:
        return [
            (course, controller)
            for course in self.courses
            for controller in self.controllers
            if not (controller in ASTAR and course not in ASTAR_COURSES)
        ]


def load_experiment_config(path: Path) -> tuple[ExperimentConfig, str]:
    require_file(path, f"experiment config {path}")
    text = path.read_text(encoding="utf-8")
    config = parse_toml_model(ExperimentConfig, text, f"experiment config {path}")
    for course in config.courses:
        load_course(course)  # an unknown course is refused here, with the known ones
    model_iterations(config, path)  # a missing model or loop iteration is refused here
    return config, text


def model_iterations(config: ExperimentConfig, path: Path) -> dict[str, Path | None]:
    """The models of the grid: label -> checkpoint (``None``: the bundled model)."""
    if config.loop is None:
        if config.model is None:
            return {"bundled": None}
        require_file(config.model, f"experiment config {path}: model {config.model}")
        from tensegrity_mpc.model.checkpoint import load_model

        load_model(config.model)  # refused here (damaged, pickled, other robot) if it must be
        return {"model": Path(config.model).resolve()}
    loop = Path(config.loop)
    status_path = loop / "loop.json"
    if not status_path.is_file():
        raise UserError(f"experiment config {path}: {loop} is not a loop run (no loop.json)")
    status = read_json_record(status_path)
    if status is None or not isinstance(status.get("iterations"), dict):
        raise UserError(f"experiment config {path}: {status_path} is damaged (not a loop status)")
    trained = sorted(int(k) for k, v in status["iterations"].items() if v.get("trained"))
    wanted = list(config.iterations) if config.iterations is not None else trained
    missing = [k for k in wanted if k not in trained]
    if missing:
        raise UserError(
            f"experiment config {path}: loop {loop} has no trained model for iteration "
            f"{', '.join(map(str, missing))} (trained: {', '.join(map(str, trained)) or 'none'})"
        )
    return {
        f"iteration-{k}": (loop / f"iteration-{k}" / "model" / "best.pt").resolve() for k in wanted
    }


def trial_folder(
    out: Path, course: str, controller: str, trial: int, model: str = "bundled"
) -> Path:
    return out / "trials" / Path(course).stem / controller / model / f"trial-{trial:03d}"


@contextlib.contextmanager
def claimed_trial(folder: Path) -> Iterator[bool]:
    """Hold trial ``folder``'s lock while the trial runs: yields True when this process got
    it, False when another process is running that trial. The lock (an ``flock`` on
    ``trial-NNN.lock`` beside the folder) is released by the kernel when its holder exits or
    is killed, so a stopped run never leaves a trial claimed."""
    lock = folder.with_name(f"{folder.name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:  # closing the file releases the lock
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        yield True


def run_trial(
    course: str,
    controller: str,
    folder: Path,
    model_label: str,
    model_path: Path | None,
    seed: int,
    time_limit: float | None,
    settings: MPPISettings,
    primitive_effects: str,
    video: bool = False,
    face: int | None = None,
) -> dict | None:
    """One trial (a Ray task, or called in this process): ``navigate`` into ``folder``.
    Returns its result, or ``None`` when another process is running it; a trial another
    process finished after this one listed the missing trials is read back, not re-run."""
    with claimed_trial(folder) as claimed:
        if not claimed:
            return None
        finished = folder / "result.json"
        if finished.exists():
            result = read_json_record(finished)
            if result is not None:
                return result
            set_aside(finished)  # damaged (a crash mid-write elsewhere): run it again
        if video:
            os.environ.setdefault("MUJOCO_GL", "egl")  # headless workers
        return run_episode(
            course,
            controller,
            folder,
            model_path=model_path,
            seed=seed,
            video=video,
            time_limit=time_limit,
            settings=settings,
            primitive_effects=primitive_effects,
            extra={"model_iteration": model_label},
            face=face,
        )


def run_experiment(
    config_path: Path,
    out: Path,
    parallel: ParallelSettings | None = None,
    progress: Callable[[int, int, dict | None], None] | None = None,
    command: str | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run every missing trial; return all results (finished ones read back), less the
    trials another process is running (``progress`` is told the grid's total, so a caller
    sees how many those are). Each call is logged in ``out/invocations.jsonl``
    (``command``, versions, commit) for the report. A damaged trial ``result.json``
    (truncated by a crash) is moved aside to ``result.json.damaged``, named to ``warn``
    and run again."""
    parallel = parallel or ParallelSettings(workers=1)
    config, text = load_experiment_config(config_path)
    models = model_iterations(config, config_path)
    stored = out / "experiment.toml"
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file")
    if stored.exists() and stored.read_text(encoding="utf-8") != text:
        raise UserError(f"output {out} was made by another experiment config; use a new folder")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(stored, text)
    log_invocation(out, command or f"run_experiment({str(config_path)!r}, {str(out)!r})", parallel)
    last_label = list(models)[-1]
    settings = {controller: config.mppi_settings(controller) for controller in config.controllers}
    check_resumed_settings(out, settings)
    faces = len(RobotParameters().side_faces())
    tasks = []  # run_trial's arguments, one tuple per trial
    # Trial-major: a run stopped early holds every cell with fewer trials, not some cells.
    for trial in range(config.trials):
        for course, controller in config.cells():
            labelled = {"oracle": None} if controller in ORACLE_CONTROLLERS else models
            for label, model_path in labelled.items():
                folder = trial_folder(out.resolve(), course, controller, trial, label)
                video = config.videos and trial == 0 and label in (last_label, "oracle")
                tasks.append(
                    (
                        course,
                        controller,
                        folder,
                        label,
                        model_path,
                        config.seed + trial,
                        config.time_limit,
                        settings[controller],
                        config.primitive_effects,
                        video,
                        trial % faces if config.start_faces == "cycle" else None,
                    )
                )
    total = len(tasks)
    results, missing = [], []
    for task in tasks:
        path = task[2] / "result.json"
        result = read_json_record(path) if path.exists() else None
        if result is None and path.exists():
            aside = set_aside(path)
            if warn is not None:
                warn(
                    f"trial {task[2]}: damaged result.json moved to {aside.name}; running it again"
                )
        if result is None:
            missing.append(task)
        else:
            results.append(result)
    if progress is not None:
        progress(len(results), total, None)

    def finished(index: int, result: dict | None) -> None:
        if result is None:  # another process holds this trial
            return
        results.append(result)
        if progress is not None:
            progress(len(results), total, result)

    run_tasks(run_trial, missing, parallel, finished)
    return results


def check_resumed_settings(out: Path, settings: dict[str, MPPISettings]) -> None:
    """``UserError`` when run ``out``'s finished trials of a controller ran with other MPPI
    settings than ``settings`` gives it now: the config's text is the same, but a preset's
    values changed since (e.g. an option that joined ``tuned``), and resuming would mix two
    controllers in one cell. A setting absent from an older ``result.json`` counts with
    the paper preset's value, which every run had before the option existed (as
    ``data.manifest.read_manifest`` reads old datasets); the hybrid-only settings are not
    compared for MPPI alone, which ignores them."""
    defaults = dataclasses.asdict(MPPIOptions(preset="paper").settings())
    for controller, expected in settings.items():
        current = dataclasses.asdict(expected)
        ignored = {"preset", *(() if controller in HYBRID_CONTROLLERS else HYBRID_ONLY_SETTINGS)}
        for path in sorted((out / "trials").glob(f"*/{controller}/*/trial-*/result.json")):
            try:
                recorded = json.loads(path.read_text(encoding="utf-8"))["mppi_settings"]
            except (OSError, ValueError, KeyError, TypeError):
                continue  # damaged: it is set aside and run again
            for name, value in current.items():
                before = recorded.get(name, defaults[name])
                if name not in ignored and before != value:
                    raise UserError(
                        f"output {out}: its finished {controller} trials ran with {name} = "
                        f"{before}, the config now gives {value} (a preset changed since); "
                        "use a new folder"
                    )
            break  # one finished trial speaks for the controller's others


def log_invocation(out: Path, command: str, parallel: ParallelSettings) -> None:
    """Append what is being run, with which software, to ``out/invocations.jsonl``."""
    import datetime

    from tensegrity_mpc.provenance import git_commit, software_versions

    log = out / "invocations.jsonl"
    previous = log.read_text(encoding="utf-8") if log.exists() else ""
    entry = {
        "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": command,
        "workers": parallel.workers,
        "ray_address": parallel.ray_address,
        "git_commit": git_commit(),
        "versions": software_versions(),
    }
    write_text_atomic(log, previous + json.dumps(entry) + "\n")
