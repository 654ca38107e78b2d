"""The dataset manifest: ``manifest.json`` beside the episode files.

A dataset folder holds ``manifest.json`` and ``episode-NNNNNN.npz`` files. The manifest
says what produced the data (controller, model, courses, seeds, package version, git
commit, robot parameters) and lists every finished episode with its course, seed and
length. It is rewritten atomically after each episode, so it never lists a file that is
not complete.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from tensegrity_mpc.control.settings import PRESETS, prefixed_mppi_options
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import write_json_atomic
from tensegrity_mpc.validation import Seed, describe_validation_error

MANIFEST_NAME = "manifest.json"
DATASET_FORMAT = "tensegrity-mpc/trajectories"
DATASET_FORMAT_VERSION = 1


class EpisodeEntry(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    index: int = Field(ge=0)
    file: str
    course: str
    variant_seed: int
    seed: int
    face: int
    steps: int = Field(ge=0)
    sim_time: float = Field(ge=0.0, description="s")
    bytes: int = Field(ge=0)


#: Where collection episodes start (``CollectionSettings.starts``).
Starts = Literal["anywhere", "course", "route"]
STARTS: tuple[str, ...] = get_args(Starts)


class CollectionSettings(prefixed_mppi_options("mppi_", default_preset="paper")):
    """Everything that decides the episodes: a restart must ask for the same.

    ``mppi_preset``, ``mppi_samples``, ``mppi_horizon``, ... (the settings of MPPI-driven
    collection) are ``MPPIOptions`` (``control.settings``) with a prefix. ``collect``
    writes every one of them; a manifest that leaves some out was written before they
    existed, with the paper's settings, so they are read as ``paper``'s.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    controller: str
    model: str | None = None
    courses: list[str]
    episodes: int = Field(gt=0, le=1_000_000)
    seed: Seed
    episode_duration: float = Field(gt=0.0, le=86400.0, description="s")
    end_cap_noise: float = Field(ge=0.0, description="m")
    rest_length_noise: float = Field(ge=0.0, description="m")
    starts: Starts = Field(
        "anywhere",
        description="where episodes start: anywhere over the course with a random heading "
        "(manifests written before this field), at the course's own start facing its "
        "goal, so that controller episodes meet the course's obstacles in order, or along "
        "the route from there to the goal (data.starts), so that short episodes reach them",
    )
    explore: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="chance that an MPPI decision of a controller episode is replaced by one "
        "of that solve's candidates, played for its whole horizon "
        "(control.exploration; 0, no exploration: manifests written before this field)",
    )


class DatasetManifest(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: str = DATASET_FORMAT
    format_version: int = DATASET_FORMAT_VERSION
    settings: CollectionSettings
    provenance: dict[str, Any]
    episodes: list[EpisodeEntry] = Field(default_factory=list)

    def total_steps(self) -> int:
        return sum(entry.steps for entry in self.episodes)


def read_manifest(folder: Path) -> DatasetManifest:
    """The manifest of dataset ``folder``; one-line ``UserError`` when absent or wrong."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        raise UserError(f"dataset {folder}: no {MANIFEST_NAME} (not a tensegrity-mpc dataset)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserError(f"dataset {folder}: unreadable {MANIFEST_NAME}: {error}") from None
    if not isinstance(data, dict) or data.get("format") != DATASET_FORMAT:
        raise UserError(f"dataset {folder}: {MANIFEST_NAME} is not a trajectory dataset manifest")
    if data.get("format_version") != DATASET_FORMAT_VERSION:
        raise UserError(
            f"dataset {folder}: format version {data.get('format_version')}, "
            f"this package reads {DATASET_FORMAT_VERSION}"
        )
    settings = data.get("settings")
    if isinstance(settings, dict):
        # An option the manifest lacks did not exist when it was written: its episodes ran
        # with the paper's value, whatever its preset gives now (tuned has changed since,
        # e.g. corridor_width), so that a restart is compared with what really ran.
        data["settings"] = {
            **{f"mppi_{name}": value for name, value in PRESETS["paper"].items()},
            **settings,
        }
    try:
        return DatasetManifest.model_validate(data)
    except ValidationError as error:
        raise UserError(
            f"dataset {folder}: {MANIFEST_NAME}: {describe_validation_error(error)}"
        ) from None


def write_manifest(folder: Path, manifest: DatasetManifest) -> None:
    write_json_atomic(Path(folder) / MANIFEST_NAME, manifest.model_dump(mode="json"))
