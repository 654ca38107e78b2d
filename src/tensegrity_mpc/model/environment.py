"""A course's surfaces as tensors: the ground, then one row per box.

The ground is row 0, of kind ``plane``: the plane z = 0, or on a course with terrain the
heightfield (``terrain``), whose contact is the tangent plane under each robot node
(``model.terrain_contact``), so the features keep their form and the model its shape.
The flat-ground baseline of the earlier GNN sees only the ground; a model with
``terrain_contact = false`` (the planar-only baseline) sees the plane z = 0 everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.model.terrain_contact import TerrainTensors

KINDS = ("plane", "wall", "ramp", "ceiling", "floor")


@dataclass
class EnvironmentTensors:
    """``E`` surfaces, optionally batched ``[B, E, ...]``. Row 0 is always the ground.

    For the plane row the box fields are placeholders (``is_plane`` says which rule applies).
    ``terrain``: the ground's heightfield (alone, shared by every sample, or batched), or
    ``None`` for the plane z = 0.
    """

    kinds: torch.Tensor  # [..., E] long, index into KINDS
    centers: torch.Tensor  # [..., E, 3] m
    rotations: torch.Tensor  # [..., E, 3, 3] world from box
    half_sizes: torch.Tensor  # [..., E, 3] m
    mask: torch.Tensor  # [..., E] bool, False for padding
    terrain: TerrainTensors | None = None

    @property
    def count(self) -> int:
        return int(self.kinds.shape[-1])

    @property
    def is_plane(self) -> torch.Tensor:
        return self.kinds == 0

    def to(self, device: torch.device | str, dtype: torch.dtype) -> EnvironmentTensors:
        return EnvironmentTensors(
            kinds=self.kinds.to(device),
            centers=self.centers.to(device, dtype),
            rotations=self.rotations.to(device, dtype),
            half_sizes=self.half_sizes.to(device, dtype),
            mask=self.mask.to(device),
            terrain=None if self.terrain is None else self.terrain.to(device, dtype),
        )

    def expand(self, batch: int) -> EnvironmentTensors:
        """Add a batch dimension of size ``batch`` (a view; a terrain stays shared)."""
        return EnvironmentTensors(
            kinds=self.kinds.expand(batch, -1),
            centers=self.centers.expand(batch, -1, -1),
            rotations=self.rotations.expand(batch, -1, -1, -1),
            half_sizes=self.half_sizes.expand(batch, -1, -1),
            mask=self.mask.expand(batch, -1),
            terrain=self.terrain,
        )

    def rotated_about_z(self, rotation: torch.Tensor) -> EnvironmentTensors:
        """Batched environments turned by ``rotation`` ``[B, 3, 3]`` (a rotation about z)."""
        return EnvironmentTensors(
            kinds=self.kinds,
            centers=torch.einsum("bij,bej->bei", rotation, self.centers),
            rotations=torch.einsum("bij,bejk->beik", rotation, self.rotations),
            half_sizes=self.half_sizes,
            mask=self.mask,
            terrain=None if self.terrain is None else self.terrain.rotated_about_z(rotation),
        )


def environment_tensors(
    course: Course | None,
    flat_ground_only: bool = False,
    surfaces: int | None = None,
    terrain_contact: bool = True,
) -> EnvironmentTensors:
    """The surfaces of ``course`` (just the ground if ``flat_ground_only`` or no course).

    ``surfaces`` pads (with masked rows) to a fixed count so that courses batch together.
    The ground is the course's heightfield where it has one and ``terrain_contact``, else
    the plane z = 0.
    """
    terrain = None
    if course is not None and course.terrain is not None and terrain_contact:
        terrain = TerrainTensors.from_heightfield(course.heightfield(), dtype=torch.float64)
    boxes = [] if (course is None or flat_ground_only) else list(course.boxes)
    count = 1 + len(boxes)
    total = count if surfaces is None else surfaces
    if total < count:
        raise ValueError(f"course {course.name} has {count} surfaces, more than {total}")
    kinds = np.zeros(total, dtype=np.int64)
    centers = np.zeros((total, 3))
    rotations = np.tile(np.eye(3), (total, 1, 1))
    half_sizes = np.ones((total, 3))
    mask = np.zeros(total, dtype=bool)
    mask[:count] = True
    for row, box in enumerate(boxes, start=1):
        kinds[row] = KINDS.index(box.kind)
        centers[row] = box.center
        rotations[row] = box.rotation()
        half_sizes[row] = box.half_size
    return EnvironmentTensors(
        kinds=torch.from_numpy(kinds),
        centers=torch.from_numpy(centers),
        rotations=torch.from_numpy(rotations),
        half_sizes=torch.from_numpy(half_sizes),
        mask=torch.from_numpy(mask),
        terrain=terrain,
    )


def stack_environments(environments: list[EnvironmentTensors]) -> EnvironmentTensors:
    """Batch environments of equal surface count ``[B, E, ...]``; where any has terrain,
    the heights are padded to one grid (level grounds as the plane's 2 x 2 grid)."""
    return EnvironmentTensors(
        kinds=torch.stack([e.kinds for e in environments]),
        centers=torch.stack([e.centers for e in environments]),
        rotations=torch.stack([e.rotations for e in environments]),
        half_sizes=torch.stack([e.half_sizes for e in environments]),
        mask=torch.stack([e.mask for e in environments]),
        terrain=stack_terrains([e.terrain for e in environments]),
    )


def stack_terrains(terrains: list[TerrainTensors | None]) -> TerrainTensors | None:
    """One batched terrain ``[B, R, C]`` from unbatched ones (``None``: level ground)."""
    if all(terrain is None for terrain in terrains):
        return None
    like = next(terrain for terrain in terrains if terrain is not None).heights
    filled = [
        TerrainTensors.level(like.dtype, like.device) if terrain is None else terrain
        for terrain in terrains
    ]
    if any(terrain.batched or terrain.rotation is not None for terrain in filled):
        raise ValueError("stack_terrains takes unbatched, unturned terrains")
    rows = max(terrain.heights.shape[0] for terrain in filled)
    columns = max(terrain.heights.shape[1] for terrain in filled)
    heights = like.new_zeros(len(filled), rows, columns)
    for index, terrain in enumerate(filled):
        heights[index, : terrain.heights.shape[0], : terrain.heights.shape[1]] = terrain.heights
    return TerrainTensors(
        heights,
        torch.stack([terrain.origin for terrain in filled]),
        torch.tensor([terrain.resolution for terrain in filled], dtype=like.dtype),
        torch.tensor([list(terrain.heights.shape) for terrain in filled]),
    )
