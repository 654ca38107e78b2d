"""Model and training configuration: typed, validated, loaded from TOML."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from tensegrity_mpc.control.settings import PresetName
from tensegrity_mpc.courses import Course
from tensegrity_mpc.model.environment import EnvironmentTensors, environment_tensors
from tensegrity_mpc.model.graph import GraphSettings
from tensegrity_mpc.validation import Seed, parse_toml, require_file, validate


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ModelConfig(_Strict):
    """The network and what its graph contains."""

    latent: int = Field(64, ge=4, description="width of every latent and hidden layer")
    message_passing_steps: int = Field(3, ge=1)
    horizon: int = Field(10, ge=1, description="h: control steps predicted per call")
    command_history: int = Field(10, ge=0, description="past commands on cable edges")
    contact_threshold: float = Field(0.05, gt=0.0, description="m: contact edges below this")
    distance_clamp: float = Field(0.1, gt=0.0, description="m: node distance features clamp")
    nearest_surfaces: int = Field(3, ge=1, description="k smallest distances per node")
    contact_edges: bool = True
    distance_features: bool = True
    flat_ground_only: bool = Field(False, description="see only the ground, no boxes (baseline)")
    terrain_contact: bool = Field(
        True,
        description="ground contact against a course's heightfield; false: the plane z = 0 "
        "everywhere (the planar-only baseline of rough terrain)",
    )
    exact_rest_lengths: bool = Field(
        False,
        description="the cables' rest lengths from the motor model (each command reels at "
        "its share of max_cable_speed, clamped to the winch's limits: what the simulator "
        "does) instead of the network's rest-length decoder; false: learned, as the paper",
    )

    def environment(self, course: Course | None, surfaces: int | None = None) -> EnvironmentTensors:
        """The surfaces this model sees of ``course`` (``model.environment``)."""
        return environment_tensors(course, self.flat_ground_only, surfaces, self.terrain_contact)

    def graph_settings(self) -> GraphSettings:
        return GraphSettings(
            command_history=self.command_history,
            horizon=self.horizon,
            contact_threshold=self.contact_threshold,
            distance_clamp=self.distance_clamp,
            nearest_surfaces=self.nearest_surfaces,
            contact_edges=self.contact_edges,
            distance_features=self.distance_features,
            flat_ground_only=self.flat_ground_only,
        )


#: The paper's four variants: (a) the flat-ground baseline of the earlier GNN (the plane
#: z = 0 only, even on terrain), (b) contact edges only, (c) distance-to-contact node
#: features only, (d) both; and (e) the rough-terrain baseline: (d) with planar-only
#: contact (boxes and the plane z = 0, never the heightfield).
VARIANTS: dict[str, dict[str, bool]] = {
    "flat_ground": {
        "contact_edges": True,
        "distance_features": True,
        "flat_ground_only": True,
        "terrain_contact": False,
    },
    "edges_only": {
        "contact_edges": True,
        "distance_features": False,
        "flat_ground_only": False,
        "terrain_contact": True,
    },
    "distances_only": {
        "contact_edges": False,
        "distance_features": True,
        "flat_ground_only": False,
        "terrain_contact": True,
    },
    "full": {
        "contact_edges": True,
        "distance_features": True,
        "flat_ground_only": False,
        "terrain_contact": True,
    },
    "planar_only": {
        "contact_edges": True,
        "distance_features": True,
        "flat_ground_only": False,
        "terrain_contact": False,
    },
}


class CurriculumStage(_Strict):
    until_step: int = Field(ge=1, description="this stage lasts up to this optimiser step")
    calls: int = Field(ge=1, description="autoregressive model calls per training rollout")


class TrainConfig(_Strict):
    """How to train. Every field has a default; a TOML file overrides any of them."""

    model: ModelConfig = ModelConfig()
    variant: str | None = Field(None, description="one of VARIANTS; sets the contact flags")
    seed: Seed = 0
    steps: int = Field(3000, ge=1, description="optimiser steps")
    batch_size: int = Field(32, ge=1)
    learning_rate: float = Field(1e-3, gt=0.0)
    final_learning_rate: float = Field(1e-5, gt=0.0, description="exponential decay target")
    weight_decay: float = Field(0.0, ge=0.0)
    curriculum: tuple[CurriculumStage, ...] = (
        CurriculumStage(until_step=1000, calls=1),
        CurriculumStage(until_step=2000, calls=2),
        CurriculumStage(until_step=1_000_000, calls=4),
    )
    input_noise: float = Field(1e-4, ge=0.0, description="m, std of noise on input positions")
    rest_weight: float = Field(1.0, ge=0.0, description="weight of the rest-length loss")
    position_weight: float = Field(
        0.1, ge=0.0, description="weight of the position loss (positions / 1 cm), squared"
    )
    rotation_augmentation: bool = True
    contact_weight: float = Field(
        1.0,
        ge=1.0,
        le=1000.0,
        description="training windows in which the robot touches a wall or a ceiling are "
        "drawn this many times as often as the others (1: uniform draws); "
        "validation windows stay uniform (model.contact_windows)",
    )
    dataset_shares: tuple[Annotated[float, Field(gt=0.0)], ...] | None = Field(
        None,
        description="share of the training draws from each dataset folder, in the order "
        "given to train (normalised; within a folder, windows drawn as contact_weight "
        "says); none: in proportion to the folders' windows. E.g. short collect-candidates "
        "episodes, whose long windows are few",
    )
    ranking_weight: float = Field(
        0.0,
        ge=0.0,
        description="weight of the ranking loss: over groups of candidates played from one "
        "state (collect-candidates datasets), the squared error (1 cm units) of each "
        "candidate's end caps relative to its group's mean, what ranks candidates and a "
        "bias shared by all of them does not change; 0: off (model.train)",
    )
    turn_weight: float = Field(
        0.0,
        ge=0.0,
        description="weight of the turn loss: the squared error of the robot's heading "
        "about z at every predicted step, in units of one degree (model.metrics.turn_error); "
        "0: off (model.train)",
    )
    ranking_groups: int = Field(2, ge=1, description="candidate groups per batch")
    ranking_candidates: int = Field(
        8, ge=2, description="candidates per group (of those played from its state)"
    )
    deepen_initial: bool = Field(
        False,
        description="an initial checkpoint (train --initial) with fewer message-passing "
        "steps than [model] starts this deeper model: its steps are loaded, the added ones "
        "start as the identity, so the deeper model first predicts what the initial one "
        "did (every other weight's shape must match); false: shapes must match exactly",
    )
    added_steps_learning_rate: float | None = Field(
        None,
        gt=0.0,
        description="learning rate of the message-passing steps deepen_initial adds "
        "(decayed by the same ratio as learning_rate); none: learning_rate",
    )
    contact_margin: float = Field(
        0.01, gt=0.0, le=0.1, description="m: a wall or ceiling this near counts as touched"
    )
    normalizer_batches: int = Field(50, ge=1, description="batches accumulated into statistics")
    validation_fraction: float = Field(0.1, ge=0.0, lt=1.0)
    validate_every: int = Field(250, ge=1, description="optimiser steps between validations")
    validation_windows: int = Field(64, ge=1, description="2 s rollouts per validation")
    selection_horizon: float = Field(2.0, gt=0.0, description="s: rollout error for selection")
    selection_metric: Literal["e_pos", "spearman"] = Field(
        "e_pos",
        description="what picks best.pt at each validation: the validation rollouts' e_pos "
        "(lowest), or the median Spearman of the model's costs of MPPI's candidates against "
        "MuJoCo's at the states of train's --planning-episodes (highest; "
        "experiments.planning, measured at every validation whenever those are given)",
    )
    planning_states: int = Field(10, ge=1, description="planning states per course")
    planning_samples: int = Field(128, ge=2, description="candidates per planning state")
    planning_preset: PresetName = Field(
        "gentle", description="the MPPI preset whose candidates, horizon and cost are judged"
    )
    threads: int = Field(0, ge=0, description="torch threads; 0 keeps torch's default")

    @model_validator(mode="after")
    def _check_ranking(self) -> TrainConfig:
        rows = self.ranking_groups * self.ranking_candidates
        if self.ranking_weight > 0 and rows > self.batch_size:
            raise ValueError(
                f"ranking_groups x ranking_candidates = {rows} rows exceed batch_size = "
                f"{self.batch_size}"
            )
        if self.added_steps_learning_rate is not None and not self.deepen_initial:
            raise ValueError("added_steps_learning_rate needs deepen_initial = true")
        return self

    @model_validator(mode="after")
    def _apply_variant(self) -> TrainConfig:
        if self.variant is None:
            return self
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; known: {', '.join(VARIANTS)}")
        flags = VARIANTS[self.variant]
        if any(getattr(self.model, key) != value for key, value in flags.items()):
            object.__setattr__(self, "model", self.model.model_copy(update=flags))
        return self


def load_train_config(path: Path | str | None, **overrides) -> TrainConfig:
    """A training config from TOML (or the defaults), with ``overrides`` applied."""
    data: dict = {}
    label = f"training config {path or '(defaults)'}"
    if path is not None:
        path = Path(path)
        require_file(path, f"training config {path}")
        data = parse_toml(path.read_text(encoding="utf-8"), label)
    data.update({key: value for key, value in overrides.items() if value is not None})
    return validate(TrainConfig, data, label)
