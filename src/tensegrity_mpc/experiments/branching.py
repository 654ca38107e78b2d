"""The planner's own candidates played out by the simulator from recorded states: training
data on the plans a model must rank (``tensegrity-mpc collect-candidates``).

MPPI chooses among candidate sequences that all start at one state, so what it needs of a
model is the *difference* that the controls make from there. Executed trajectories show
one sequence per state (the one chosen, or with ``collect --explore`` now and then one
other); this shows several from the same state, drawn as the controller draws them.

At ``states`` states of each episode of a dataset of controller episodes (evenly spaced,
each with ``history`` samples before it and a whole horizon after), the MPPI sampler of
``navigate`` and ``evaluate-planning`` (``planning.candidate_sampler``: ``preset``'s noise,
horizon and primitive proposals, around what the controller then did) draws ``samples``
candidates; ``candidates`` of them, chosen at random without replacement (seeded), are
played in the simulator from the recorded physics state (after a reset, and with the
recorded solver warm start: an episode does not depend on which was played before it).
Each becomes one episode of the new dataset (the ``data.episode`` format): the ``history`` samples
before the state as recorded (mode ``executed``), then the candidate's commands and the
states they lead to (mode ``candidate``). So a training window that starts at the branch
point sees the history the controller saw and predicts what the candidate does.

The new dataset's manifest says ``controller = "candidates"``, carries the preset's MPPI
settings, and records under ``provenance.candidates`` what it was branched from (the
source dataset, states, samples, candidates, history, seed); each episode's metadata names
its source episode, sample index and candidate number (``branch``). Re-running the same
command resumes it (the states' candidates are drawn from a stream seeded per state, so
they do not depend on what was done before); a folder holding another dataset is refused.
The states must not be those a model is then judged on (``evaluate-planning``'s), nor
those that choose its checkpoint (``train --planning-episodes``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import Course
from tensegrity_mpc.data.collect import check_dataset_folder, check_training_courses
from tensegrity_mpc.data.episode import (
    STATE_KEYS,
    CorruptEpisodeError,
    Episode,
    EpisodeRecorder,
    load_episode,
    save_episode,
)
from tensegrity_mpc.data.manifest import (
    CollectionSettings,
    DatasetManifest,
    EpisodeEntry,
    read_manifest,
    write_manifest,
)
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.planning import candidate_sampler, history_at, state_indices
from tensegrity_mpc.provenance import provenance
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim.simulator import ObservationNoise, TensegritySim

CONTROLLER = "candidates"  #: the manifest's ``settings.controller`` of such a dataset
EXECUTED, CANDIDATE = "executed", "candidate"  #: the episodes' mode names


def branch_episode(
    sim: TensegritySim,
    source: Episode,
    index: int,
    controls: np.ndarray,
    history: int,
    metadata: dict,
    seed: int,
) -> Episode | None:
    """The episode that plays ``controls`` ``[T, 6]`` from sample ``index`` of ``source``
    in ``sim`` (a simulator of ``source``'s course), after ``source``'s ``history`` samples
    before ``index``; ``seed`` seeds the observation noise (if ``sim`` has any). ``None``
    when the simulation diverges (what follows would not be physics)."""
    # A reset first: no noise stream left by the previous branch (the physics state, warm
    # start included, is the recorded one).
    sim.reset(seed=seed)
    sim.set_physics_state(source["physics_state"][index])
    recorder = EpisodeRecorder(sim, metadata)
    recorder.record_state()
    for command in controls:
        recorder.record_command(command, CANDIDATE)
        sim.step(command)
        if sim.unstable:
            return None
        recorder.record_state()
    branch = recorder.episode()
    before = slice(index - history, index)
    arrays = {key: np.concatenate([source[key][before], branch[key]]) for key in STATE_KEYS}
    arrays["commands"] = np.concatenate([source["commands"][before], branch["commands"]])
    arrays["modes"] = np.concatenate(
        [np.zeros(history, dtype=np.int32), branch["modes"] + 1]
    ).astype(np.int32)
    return Episode(arrays=arrays, mode_names=[EXECUTED, CANDIDATE], metadata=metadata)


def _settings(
    source: DatasetManifest, preset: str, samples: int, episodes: int, seed: int, seconds: float
) -> CollectionSettings:
    options = MPPIOptions(preset=preset, samples=samples)
    values = source.settings.model_dump()
    values.update(
        controller=CONTROLLER,
        model=None,
        episodes=episodes,
        seed=seed,
        episode_duration=seconds,
        explore=0.0,
        **{f"mppi_{name}": value for name, value in options.model_dump().items()},
    )
    return CollectionSettings.model_validate(values)


def collect_candidates(
    dataset: Path,
    out: Path,
    states: int = 10,
    candidates: int = 16,
    samples: int = 128,
    preset: str = "gentle",
    history: int = 10,
    seed: int = 0,
    progress: Callable[[int, int, float], None] | None = None,
) -> DatasetManifest:
    """Branch ``candidates`` of ``samples`` candidates at ``states`` states of every
    episode of ``dataset`` into the dataset folder ``out`` (module docstring); resumes
    ``out``. ``progress(done, total, sim_seconds_per_second)`` after each episode."""
    dataset, out = Path(dataset), Path(out)
    source = read_manifest(dataset)
    if not source.episodes:
        raise UserError(f"dataset {dataset}: no episodes")
    if not 1 <= candidates <= samples:
        raise UserError(f"--candidates must be in [1, --samples = {samples}], got {candidates}")
    if history < 2:
        raise UserError(f"--history must be >= 2 samples (a model reads two), got {history}")
    check_training_courses(sorted({entry.course for entry in source.episodes}))
    settings = MPPIOptions(preset=preset, samples=samples).settings()
    params = RobotParameters()
    period = params.control_period
    steps = round(settings.horizon / period)
    plan = []  # (source entry, sample index, state number within the dataset)
    for entry in source.episodes:
        for index in state_indices(entry.steps, history, steps, states):
            plan.append((entry, index, len(plan)))
    if not plan:
        raise UserError(
            f"dataset {dataset}: no episode is long enough for {history} samples of history "
            f"and a {settings.horizon:g} s horizon"
        )
    total = len(plan) * candidates
    collection = _settings(source, preset, samples, total, seed, (history + steps) * period)
    branched = {
        "source": str(dataset),
        "states": states,
        "samples": samples,
        "candidates": candidates,
        "history": history,
        "preset": preset,
        "seed": seed,
    }
    manifest = _prepare(out, collection, branched)
    done = {entry.index: entry for entry in manifest.episodes}
    begin, simulated = time.perf_counter(), 0.0
    loaded: tuple[str, Episode, TensegritySim] | None = None
    for entry, index, number in plan:
        first = number * candidates
        if all(first + k in done for k in range(candidates)):
            continue
        if loaded is None or loaded[0] != entry.file:
            try:
                episode = load_episode(dataset / entry.file)
            except CorruptEpisodeError as error:
                raise UserError(str(error)) from None
            course = Course.model_validate(episode.metadata["course"])
            noise = ObservationNoise(**episode.metadata.get("noise", {}))
            sim = TensegritySim(course, seed=entry.seed, noise=noise, settle_time=0.0)
            loaded = (entry.file, episode, sim)
        _, episode, sim = loaded
        generator = torch.Generator().manual_seed(seed * 1_000_003 + number)
        draw = candidate_sampler(settings, period, samples, seed, generator)
        controls = draw(episode, index, history_at(episode, index, history)).numpy()
        chosen = np.random.default_rng([seed, number]).choice(samples, candidates, replace=False)
        for k, candidate in enumerate(sorted(int(c) for c in chosen)):
            episode_index = first + k
            if episode_index in done:
                continue
            metadata = {
                **{key: episode.metadata[key] for key in ("course", "seed", "face", "noise")},
                "episode_index": episode_index,
                "controller": CONTROLLER,
                "course_name": entry.course,
                "settle_time": 0.0,
                "branch": {
                    "source": str(dataset),
                    "episode": entry.file,
                    "index": int(index),
                    "candidate": candidate,
                },
            }
            branch = branch_episode(
                sim, episode, index, controls[candidate], history, metadata, episode_index
            )
            if branch is None:  # diverged: recorded as an empty episode, so resuming skips it
                branch = _empty(episode, metadata)
            path = out / f"episode-{episode_index:06d}.npz"
            save_episode(path, branch)
            done[episode_index] = EpisodeEntry(
                index=episode_index,
                file=path.name,
                course=entry.course,
                variant_seed=entry.variant_seed,
                seed=entry.seed,
                face=entry.face,
                steps=branch.steps,
                sim_time=branch.steps * period,
                bytes=path.stat().st_size,
            )
            manifest = manifest.model_copy(update={"episodes": [done[i] for i in sorted(done)]})
            write_manifest(out, manifest)
            simulated += branch.steps * period
            if progress is not None:
                rate = simulated / max(time.perf_counter() - begin, 1e-9)
                progress(len(done), total, rate)
    return manifest


def _empty(source: Episode, metadata: dict) -> Episode:
    """An episode of no steps (one sample): a branch that diverged."""
    arrays = {key: source[key][:1] for key in STATE_KEYS}
    arrays["commands"] = source["commands"][:0]
    arrays["modes"] = np.zeros(0, dtype=np.int32)
    return Episode(arrays=arrays, mode_names=[EXECUTED, CANDIDATE], metadata=metadata)


def _prepare(out: Path, settings: CollectionSettings, branched: dict) -> DatasetManifest:
    """The manifest of ``out``: its own when it holds this dataset, a new one when the
    folder is new or empty; ``UserError`` when it holds anything else
    (``data.collect.check_dataset_folder``)."""

    def differing(manifest: DatasetManifest) -> list[str]:
        earlier = manifest.provenance.get("candidates") or {}
        names = [key for key in branched if earlier.get(key) != branched[key]]
        return names or (["settings"] if manifest.settings != settings else [])

    manifest = check_dataset_folder(out, differing)
    if manifest is not None and manifest.episodes:
        return manifest
    out.mkdir(parents=True, exist_ok=True)
    manifest = DatasetManifest(
        settings=settings, provenance={**provenance(RobotParameters()), "candidates": branched}
    )
    write_manifest(out, manifest)
    return manifest
