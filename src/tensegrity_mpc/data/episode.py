"""One recorded episode: arrays sampled every control period, stored as compressed ``.npz``.

Format (version 1), ``T`` control steps, so ``T + 1`` samples of the state:

=====================  ==============  =====================================================
key                    shape, dtype    meaning (SI units)
=====================  ==============  =====================================================
``time``               [T+1] f8        s since the end of reset
``end_caps``           [T+1, 6, 3] f8  observed end caps (m), noise included
``rest_lengths``       [T+1, 6] f8     observed encoder rest lengths (m), noise included
``true_end_caps``      [T+1, 6, 3] f8  noise-free end caps (m)
``true_rest_lengths``  [T+1, 6] f8     the motors' rest lengths (m)
``rod_positions``      [T+1, 3, 3] f8  rod centres (m)
``rod_orientations``   [T+1, 3, 4] f8  rod quaternions (w, x, y, z)
``rod_linear_velocities``   [T+1, 3, 3] f8  m/s
``rod_angular_velocities``  [T+1, 3, 3] f8  rad/s, world frame
``physics_state``      [T+1, S] f8     MuJoCo's integration state (exact replay)
``commands``           [T, 6] f8       motor commands applied after sample t
``modes``              [T] i4          index into ``mode_names`` of what chose command t
``mode_names``         [K] str         e.g. ``random``, ``roll_forward``
``metadata``           [] str          JSON: format, version, course (full), seed, face,
                                       noise, controller, episode index
=====================  ==============  =====================================================
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import atomic_output_path
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

EPISODE_FORMAT = "tensegrity-mpc/episode"
EPISODE_FORMAT_VERSION = 1
STATE_KEYS = (
    "time",
    "end_caps",
    "rest_lengths",
    "true_end_caps",
    "true_rest_lengths",
    "rod_positions",
    "rod_orientations",
    "rod_linear_velocities",
    "rod_angular_velocities",
    "physics_state",
)


class CorruptEpisodeError(UserError):
    """An episode file that cannot be read or is inconsistent."""


@dataclass
class Episode:
    """A recorded episode (see the module docstring for the arrays)."""

    arrays: dict[str, np.ndarray]
    mode_names: list[str]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(self.arrays["commands"].shape[0])

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]


def save_episode(path: Path, episode: Episode) -> None:
    """Write ``episode`` to ``path`` (``.npz``, compressed) atomically."""
    metadata = dict(episode.metadata)
    metadata.update(format=EPISODE_FORMAT, format_version=EPISODE_FORMAT_VERSION)
    with atomic_output_path(path) as temporary, open(temporary, "wb") as handle:
        np.savez_compressed(
            handle,
            **episode.arrays,
            mode_names=np.array(episode.mode_names, dtype=str),
            metadata=np.array(json.dumps(metadata, sort_keys=True)),
        )


def load_episode(path: Path) -> Episode:
    """Read and check an episode file; ``CorruptEpisodeError`` names what is wrong."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as error:
        raise CorruptEpisodeError(f"episode {path}: unreadable ({error})") from None
    try:
        metadata = json.loads(str(arrays.pop("metadata")))
        mode_names = [str(name) for name in arrays.pop("mode_names")]
    except (KeyError, json.JSONDecodeError) as error:
        raise CorruptEpisodeError(f"episode {path}: missing or bad metadata ({error})") from None
    if metadata.get("format") != EPISODE_FORMAT:
        raise CorruptEpisodeError(f"episode {path}: not a tensegrity-mpc episode")
    if metadata.get("format_version") != EPISODE_FORMAT_VERSION:
        raise CorruptEpisodeError(
            f"episode {path}: format version {metadata.get('format_version')}, "
            f"this package reads {EPISODE_FORMAT_VERSION}"
        )
    missing = [key for key in (*STATE_KEYS, "commands", "modes") if key not in arrays]
    if missing:
        raise CorruptEpisodeError(f"episode {path}: missing arrays {', '.join(missing)}")
    steps = arrays["commands"].shape[0]
    for key in STATE_KEYS:
        if arrays[key].shape[0] != steps + 1:
            raise CorruptEpisodeError(
                f"episode {path}: {key} has {arrays[key].shape[0]} samples, expected {steps + 1}"
            )
    if arrays["modes"].shape != (steps,) or (steps and arrays["modes"].max() >= len(mode_names)):
        raise CorruptEpisodeError(f"episode {path}: modes do not match the commands")
    for key in ("end_caps", "rest_lengths", "commands"):
        if not np.all(np.isfinite(arrays[key])):
            raise CorruptEpisodeError(f"episode {path}: {key} holds NaN or infinity")
    return Episode(arrays=arrays, mode_names=mode_names, metadata=metadata)


class EpisodeRecorder:
    """Collects samples from a ``TensegritySim`` as it runs, then builds an ``Episode``."""

    def __init__(self, sim, metadata: dict[str, Any]) -> None:
        self.sim = sim
        self.metadata = metadata
        self._samples: dict[str, list[np.ndarray]] = {key: [] for key in STATE_KEYS}
        self._commands: list[np.ndarray] = []
        self._modes: list[int] = []
        self._mode_names: list[str] = []

    def record_state(self) -> None:
        """Record the simulator's current sample (call after reset and after every step)."""
        sim = self.sim
        observation = sim.observation()
        state = sim.state()
        values = {
            "time": np.array(observation.time),
            "end_caps": observation.end_caps,
            "rest_lengths": observation.rest_lengths,
            "true_end_caps": sim.true_end_caps(),
            "true_rest_lengths": sim.true_rest_lengths(),
            "rod_positions": state.positions,
            "rod_orientations": state.orientations,
            "rod_linear_velocities": state.linear_velocities,
            "rod_angular_velocities": state.angular_velocities,
            "physics_state": sim.physics_state(),
        }
        for key, value in values.items():
            self._samples[key].append(np.asarray(value, dtype=float))

    def record_command(self, command: np.ndarray, mode: str) -> None:
        """Record the command about to be applied and what chose it."""
        if mode not in self._mode_names:
            self._mode_names.append(mode)
        self._commands.append(np.asarray(command, dtype=float).copy())
        self._modes.append(self._mode_names.index(mode))

    @property
    def steps(self) -> int:
        return len(self._commands)

    def drop_unfinished_step(self) -> None:
        """Forget the last command if no state was recorded after it, and else the last
        command and its state: for a step whose simulation diverged."""
        if not self._commands:
            return
        samples = len(next(iter(self._samples.values())))
        if samples > len(self._commands):  # the state after the last command is recorded
            for values in self._samples.values():
                values.pop()
        self._commands.pop()
        self._modes.pop()

    def episode(self) -> Episode:
        arrays = {key: np.stack(values) for key, values in self._samples.items()}
        arrays["commands"] = np.array(self._commands, dtype=float).reshape(-1, NUM_ACTUATED_CABLES)
        arrays["modes"] = np.array(self._modes, dtype=np.int32)
        return Episode(arrays=arrays, mode_names=list(self._mode_names), metadata=self.metadata)
