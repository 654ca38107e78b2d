"""Collect trajectory datasets: ``tensegrity-mpc collect``.

Episode ``i`` of a dataset is fully decided by the collection settings and ``i``: its
course (the settings' courses in turn; randomised variants drawn per episode), its seed,
its random start (position, heading, resting face) and its controller's random choices.
So a killed collection, restarted with the same command, skips the episodes the manifest
lists and re-records the rest, losing and duplicating nothing.

The ``primitives`` controller (iteration 0 of the paper's loop) runs random sequences of
the motion primitives, mixed with stretches of random cable commands for coverage.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.courses.variants import VARIANT_SUFFIX, start_anywhere
from tensegrity_mpc.data.episode import (
    CorruptEpisodeError,
    EpisodeRecorder,
    load_episode,
    save_episode,
)
from tensegrity_mpc.data.manifest import (
    MANIFEST_NAME,
    CollectionSettings,
    DatasetManifest,
    EpisodeEntry,
    read_manifest,
    write_manifest,
)
from tensegrity_mpc.data.starts import start_on_route
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.parallel import ParallelSettings, run_tasks
from tensegrity_mpc.primitives import NAMES, PrimitiveRunner, load_gait_library
from tensegrity_mpc.provenance import provenance
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES, RobotParameters
from tensegrity_mpc.sim import ObservationNoise, TensegritySim

CONTROLLERS = ("primitives",)
#: An episode runner: (sim at rest, recorder, settings, rng) -> None; it must record every
#: command and state (``EpisodeRecorder``) until the episode's duration or an early end.
EpisodeRunner = Callable[..., None]
PRIMITIVE_PROBABILITY = 0.75  # chance that the next stretch is a primitive, not random
RANDOM_STRETCH = (0.5, 2.0)  # s, length of a stretch of random commands
RANDOM_HOLD = (0.1, 0.5)  # s, each random command is held this long


def episode_file(index: int) -> str:
    return f"episode-{index:06d}.npz"


def episode_seed(settings_seed: int, index: int) -> int:
    """A 32-bit seed for episode ``index``, independent across episodes."""
    return int(np.random.SeedSequence([settings_seed, index]).generate_state(1)[0])


def check_training_courses(names: list[str]) -> list[Course]:
    """Load the courses; refuse any kept out of training (``training = false``)."""
    courses = []
    for name in names:
        course = load_course(name)
        if not course.training:
            raise UserError(f"course {name} is kept out of training data (training = false)")
        courses.append(course)
    return courses


def episode_course(settings: CollectionSettings, index: int, seed: int) -> tuple[Course, int]:
    """The course of episode ``index`` and its variant seed.

    With ``starts = "anywhere"`` the start is drawn anywhere over the course (clear of
    walls and ceilings) with a random heading, so that the data covers contact with every
    obstacle, not only the neighbourhood of the course's start; with ``"course"`` it is
    the course's own (a random variant's is already moved), so that a controller meets
    the obstacles on its way to the goal, as in navigation; with ``"route"`` it is drawn
    along the wavefront's path from there to the goal, facing along it
    (``data.starts.start_on_route``), so that short episodes reach the hard parts.
    """
    name = settings.courses[index % len(settings.courses)]
    variant_seed = seed if name.endswith(VARIANT_SUFFIX) else 0
    course = load_course(name, variant_seed=variant_seed)
    if settings.starts == "course":
        return course, variant_seed
    if settings.starts == "route":
        return start_on_route(course, np.random.default_rng([seed, 1])), variant_seed
    return start_anywhere(course, np.random.default_rng([seed, 1])), variant_seed


def _run_primitives_controller(
    sim: TensegritySim,
    recorder: EpisodeRecorder,
    duration: float,
    rng: np.random.Generator,
    gaits: str = "bundled",
) -> None:
    """Random primitives (of the gait library ``gaits``: a bundled name or a file) and
    random-command stretches until ``duration`` or out of bounds."""
    library = load_gait_library(gaits)
    dt = sim.params.control_period
    steps = round(duration / dt)

    def step(command: np.ndarray, mode: str) -> bool:
        recorder.record_command(command, mode)
        sim.step(command)
        recorder.record_state()
        x, y = sim.true_end_caps().mean(axis=0)[:2]
        # A diverged simulation (MuJoCo reset it) ends the episode: what follows is not it.
        if sim.unstable:
            recorder.drop_unfinished_step()
            return False
        return recorder.steps < steps and sim.course.inside_bounds(x, y)

    going = True
    while going:
        if rng.random() < PRIMITIVE_PROBABILITY:
            name = NAMES[int(rng.integers(len(NAMES)))]
            runner = PrimitiveRunner(name, library=library, params=sim.params)
            runner.start(sim.observation())
            while going:
                command = runner.command(sim.observation())
                if runner.done:
                    break
                going = step(command, name)
        else:
            stretch = rng.uniform(*RANDOM_STRETCH)
            elapsed = 0.0
            while going and elapsed < stretch:
                hold = rng.uniform(*RANDOM_HOLD)
                command = rng.uniform(-1.0, 1.0, NUM_ACTUATED_CABLES)
                for _ in range(max(1, round(hold / dt))):
                    going = step(command, "random")
                    if not going:
                        break
                elapsed += hold


def record_episode(
    settings: CollectionSettings, index: int, runners: dict[str, EpisodeRunner] | None = None
) -> tuple:
    """Simulate episode ``index``; returns ``(episode, entry fields)``."""
    seed = episode_seed(settings.seed, index)
    course, variant_seed = episode_course(settings, index, seed)
    noise = ObservationNoise(
        end_cap_std=settings.end_cap_noise, rest_length_std=settings.rest_length_noise
    )
    sim = TensegritySim(course, seed=seed, noise=noise)
    sim.reset()
    metadata = {
        "episode_index": index,
        "controller": settings.controller,
        "course": course.model_dump(mode="json"),
        "course_name": settings.courses[index % len(settings.courses)],
        "variant_seed": variant_seed,
        "seed": seed,
        "face": sim.face,
        "settle_time": sim.settle_time,
        "noise": {"end_cap_std": noise.end_cap_std, "rest_length_std": noise.rest_length_std},
    }
    recorder = EpisodeRecorder(sim, metadata)
    recorder.record_state()
    rng = np.random.default_rng([seed, 2])
    if settings.controller == "primitives":
        _run_primitives_controller(
            sim, recorder, settings.episode_duration, rng, settings.mppi_gaits
        )
    elif runners and settings.controller in runners:
        runners[settings.controller](sim, recorder, settings, rng)
    else:  # guarded by validate_settings()
        raise UserError(f"unknown controller {settings.controller!r}")
    episode = recorder.episode()
    fields = {
        "course": metadata["course_name"],
        "variant_seed": variant_seed,
        "seed": seed,
        "face": sim.face,
        "steps": episode.steps,
        "sim_time": episode.steps * sim.params.control_period,
    }
    return episode, fields


def deciding(settings: CollectionSettings) -> dict:
    """The settings that decide the episodes: all of them, but for primitive-driven
    collection the MPPI options other than the gaits (no MPPI runs, so a dataset collected
    under another preset is the same dataset; the gaits are what the primitives play)."""
    values = settings.model_dump()
    if settings.controller == "primitives":
        values = {
            key: value
            for key, value in values.items()
            if not key.startswith("mppi_") or key == "mppi_gaits"
        }
    return values


def validate_settings(
    settings: CollectionSettings,
    out: Path,
    runners: dict[str, EpisodeRunner] | None = None,
    training: bool = True,
) -> None:
    """Refuse bad settings or an unusable output folder before any work starts.
    ``training=False`` (evaluation data, never trained on) allows courses kept out of
    training."""
    known = (*CONTROLLERS, *(runners or {}))
    if settings.controller not in known:
        raise UserError(f"unknown controller {settings.controller!r}; known: {', '.join(known)}")
    if settings.explore > 0 and settings.controller == "primitives":
        raise UserError("--explore replaces MPPI decisions: the primitives controller has none")
    if training:
        check_training_courses(settings.courses)
    else:
        for name in settings.courses:
            load_course(name)  # an unknown course is refused here
    new = deciding(settings)
    check_dataset_folder(
        out, lambda manifest: [k for k in new if deciding(manifest.settings).get(k) != new[k]]
    )


def check_dataset_folder(
    out: Path, differing: Callable[[DatasetManifest], list[str]]
) -> DatasetManifest | None:
    """The dataset already in the output folder ``out`` (``None``: no manifest yet), for a
    collection whose settings ``differing(manifest)`` compares with a manifest's (the names
    of what differs; none: the same dataset, to be resumed). ``UserError`` for a file, a
    folder with files but no manifest, or another dataset with episodes."""
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file, not a dataset folder")
    if (out / MANIFEST_NAME).exists():
        manifest = read_manifest(out)
        # A manifest that lists no episode (a collection stopped before its first) holds
        # nothing: the folder is free for any settings.
        names = differing(manifest) if manifest.episodes else []
        if names:
            raise UserError(
                f"output {out} holds another dataset (different {', '.join(names)}); "
                "use a new folder"
            )
        return manifest
    if out.is_dir() and any(out.iterdir()):
        raise UserError(f"output {out} is not empty and holds no dataset manifest")
    return None


def _prepare_folder(out: Path, settings: CollectionSettings) -> DatasetManifest:
    if (out / MANIFEST_NAME).exists():
        manifest = read_manifest(out)
        if manifest.episodes or manifest.settings == settings:
            return manifest
    out.mkdir(parents=True, exist_ok=True)
    manifest = DatasetManifest(settings=settings, provenance=provenance(RobotParameters()))
    write_manifest(out, manifest)
    return manifest


def collect(
    settings: CollectionSettings,
    out: Path,
    rerecord_corrupt: bool = False,
    progress: Callable[[int, int, float], None] | None = None,
    runners: dict[str, EpisodeRunner] | None = None,
    parallel: ParallelSettings | None = None,
    training: bool = True,
) -> DatasetManifest:
    """Collect (or resume) the dataset in ``out``; episodes run as ``parallel`` says
    (default: serially in this process). ``training=False``: evaluation data, which may
    use courses kept out of training (``validate_settings``).

    ``progress(done, total, sim_seconds_per_second)`` is called after each episode.
    ``runners`` adds controllers beyond ``primitives`` (the navigation controllers, from
    ``experiments.loop``).
    """
    validate_settings(settings, Path(out), runners, training=training)
    manifest = _prepare_folder(Path(out), settings)
    done = {entry.index: entry for entry in manifest.episodes}
    for index, entry in sorted(done.items()):
        try:
            load_episode(Path(out) / entry.file)
        except CorruptEpisodeError as error:
            if not rerecord_corrupt:
                raise UserError(f"{error}; re-record it with --skip-corrupt") from None
            del done[index]
    begin = time.perf_counter()
    simulated = 0.0
    folder = Path(out).resolve()
    tasks = [
        (settings, index, folder, runners)
        for index in range(settings.episodes)
        if index not in done
    ]

    def finished(_: int, fields: dict) -> None:
        nonlocal manifest, simulated
        index = fields.pop("index")
        done[index] = EpisodeEntry(index=index, file=episode_file(index), **fields)
        manifest = manifest.model_copy(update={"episodes": [done[i] for i in sorted(done)]})
        write_manifest(out, manifest)
        simulated += fields["sim_time"]
        if progress is not None:
            rate = simulated / max(time.perf_counter() - begin, 1e-9)
            progress(len(done), settings.episodes, rate)

    run_tasks(record_and_save_episode, tasks, parallel or ParallelSettings(workers=1), finished)
    return manifest


def record_and_save_episode(
    settings: CollectionSettings,
    index: int,
    out: Path,
    runners: dict[str, EpisodeRunner] | None,
) -> dict:
    """Record episode ``index`` into ``out`` (a Ray task, or called here); its manifest
    entry's fields. The manifest is written by the caller only, so it has one writer."""
    episode, fields = record_episode(settings, index, runners)
    path = out / episode_file(index)
    save_episode(path, episode)
    return {"index": index, "bytes": path.stat().st_size, **fields}


def replay_episode(path: Path) -> float:
    """Re-run an episode's commands from its recorded seed (an episode branched from a
    recorded state, ``collect-candidates``', from its first recorded physics state); the
    largest end-cap deviation (m)."""
    episode = load_episode(path)
    metadata = episode.metadata
    course = Course.model_validate(metadata["course"])
    noise = ObservationNoise(**metadata["noise"])
    sim = TensegritySim(
        course,
        seed=metadata["seed"],
        noise=noise,
        face=metadata["face"],
        settle_time=metadata["settle_time"],
    )
    sim.reset()
    if "branch" in metadata:
        sim.set_physics_state(episode["physics_state"][0])
    replayed = [sim.true_end_caps()]
    for command in episode["commands"]:
        sim.step(command)
        replayed.append(sim.true_end_caps())
    return float(np.max(np.abs(np.array(replayed) - episode["true_end_caps"])))
