"""Training windows from datasets: observation history, future commands, future targets.

A window at sample ``t`` of an episode holds

- ``history_end_caps`` ``[history, 6, 3]`` and ``history_rest_lengths`` ``[history, 6]``:
  the observations at ``t - history + 1 .. t`` (m);
- ``history_commands`` ``[history, 6]``: the commands applied after ``t - history .. t - 1``
  (zeros before the episode start);
- ``future_commands`` ``[horizon, 6]``: the commands applied after ``t .. t + horizon - 1``;
- ``future_end_caps`` ``[horizon, 6, 3]`` and ``future_rest_lengths`` ``[horizon, 6]``: the
  observations at ``t + 1 .. t + horizon``.

Only observations enter (never MuJoCo's hidden state). Train and validation sets are split
by episode, so no window of a validation episode is seen in training.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tensegrity_mpc.data.episode import CorruptEpisodeError, load_episode
from tensegrity_mpc.data.manifest import DatasetManifest, read_manifest
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

OBSERVED_KEYS = ("end_caps", "rest_lengths", "commands")


@dataclass
class LoadedEpisode:
    name: str  # "dataset-folder/episode-000000.npz"
    course: dict
    course_name: str  # as the collection named it, e.g. "incline_random"
    end_caps: np.ndarray  # [T+1, 6, 3]
    rest_lengths: np.ndarray  # [T+1, 6]
    commands: np.ndarray  # [T, 6]
    dataset: int = 0  # index of its folder among those the dataset was built from
    # For a collect-candidates episode: (folder index, state number) shared by the
    # candidates played from one recorded state, and the sample at which they branch
    # (the observation their commands start from); None for any other episode.
    branch_group: tuple[int, int] | None = None
    branch_sample: int | None = None


class TrajectoryDataset:
    """The observed arrays of every episode in one or more dataset folders."""

    def __init__(self, folders: list[Path] | Path, skip_corrupt: bool = False) -> None:
        folders = [folders] if isinstance(folders, str | Path) else list(folders)
        if not folders:
            raise UserError("no dataset folders given")
        self.manifests: list[DatasetManifest] = []
        self.episodes: list[LoadedEpisode] = []
        self.skipped: list[str] = []
        for dataset_number, folder in enumerate(folders):
            folder = Path(folder)
            manifest = read_manifest(folder)
            self.manifests.append(manifest)
            # collect-candidates numbers its episodes state by state (experiments.branching)
            branched = manifest.provenance.get("candidates") or {}
            per_state, history = branched.get("candidates"), branched.get("history")
            for entry in manifest.episodes:
                path = folder / entry.file
                try:
                    episode = load_episode(path)
                except CorruptEpisodeError as error:
                    if not skip_corrupt:
                        raise UserError(f"{error} (use --skip-corrupt to skip it)") from None
                    self.skipped.append(str(path))
                    continue
                self.episodes.append(
                    LoadedEpisode(
                        name=f"{folder.name}/{entry.file}",
                        course=episode.metadata.get("course", {}),
                        course_name=entry.course,
                        end_caps=episode["end_caps"],
                        rest_lengths=episode["rest_lengths"],
                        commands=episode["commands"],
                        dataset=dataset_number,
                        branch_group=(
                            (dataset_number, entry.index // per_state) if per_state else None
                        ),
                        branch_sample=history if per_state else None,
                    )
                )
        if not self.episodes:
            raise UserError("the datasets hold no readable episodes")

    def split(self, validation_fraction: float, seed: int) -> tuple[list[int], list[int]]:
        """Episode indices for training and validation (at least one of each if possible)."""
        if not 0.0 <= validation_fraction < 1.0:
            raise ValueError("validation_fraction must be in [0, 1)")
        order = np.random.default_rng(seed).permutation(len(self.episodes))
        count = round(validation_fraction * len(order))
        if validation_fraction > 0 and count == 0 and len(order) > 1:
            count = 1
        validation = sorted(int(i) for i in order[:count])
        training = sorted(int(i) for i in order[count:])
        return training, validation

    def window_index(
        self, episode_ids: list[int], history: int, horizon: int, stride: int = 1
    ) -> np.ndarray:
        """``[N, 2]`` (episode id, sample t) of every window that fits in its episode."""
        if history < 1 or horizon < 1 or stride < 1:
            raise ValueError("history, horizon and stride must be >= 1")
        rows = []
        for episode_id in episode_ids:
            steps = self.episodes[episode_id].commands.shape[0]
            times = np.arange(history - 1, steps - horizon + 1, stride)
            rows.append(np.stack([np.full_like(times, episode_id), times], axis=1))
        if not rows:
            return np.zeros((0, 2), dtype=int)
        return np.concatenate(rows).astype(int)

    def batch(self, index: np.ndarray, history: int, horizon: int) -> dict[str, np.ndarray]:
        """Stacked windows (see the module docstring) for rows of ``window_index``."""
        out: dict[str, list[np.ndarray]] = {
            key: []
            for key in (
                "history_end_caps",
                "history_rest_lengths",
                "history_commands",
                "future_commands",
                "future_end_caps",
                "future_rest_lengths",
            )
        }
        for episode_id, t in np.asarray(index):
            episode = self.episodes[int(episode_id)]
            past = slice(t - history + 1, t + 1)
            future = slice(t + 1, t + horizon + 1)
            out["history_end_caps"].append(episode.end_caps[past])
            out["history_rest_lengths"].append(episode.rest_lengths[past])
            commands = np.zeros((history, NUM_ACTUATED_CABLES))
            first = max(0, t - history)
            commands[history - (t - first) :] = episode.commands[first:t]
            out["history_commands"].append(commands)
            out["future_commands"].append(episode.commands[t : t + horizon])
            out["future_end_caps"].append(episode.end_caps[future])
            out["future_rest_lengths"].append(episode.rest_lengths[future])
        return {key: np.stack(values) for key, values in out.items()}
