"""A course's surfaces as tensors: the ground plane z = 0, then one row per box.

The flat-ground baseline of the earlier GNN sees only the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.errors import UserError

KINDS = ("plane", "wall", "ramp", "ceiling", "floor")


@dataclass
class EnvironmentTensors:
    """``E`` surfaces, optionally batched ``[B, E, ...]``. Row 0 is always the ground plane.

    For the plane row the box fields are placeholders (``is_plane`` says which rule applies).
    """

    kinds: torch.Tensor  # [..., E] long, index into KINDS
    centers: torch.Tensor  # [..., E, 3] m
    rotations: torch.Tensor  # [..., E, 3, 3] world from box
    half_sizes: torch.Tensor  # [..., E, 3] m
    mask: torch.Tensor  # [..., E] bool, False for padding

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
        )

    def expand(self, batch: int) -> EnvironmentTensors:
        """Add a batch dimension of size ``batch`` (a view)."""
        return EnvironmentTensors(
            kinds=self.kinds.expand(batch, -1),
            centers=self.centers.expand(batch, -1, -1),
            rotations=self.rotations.expand(batch, -1, -1, -1),
            half_sizes=self.half_sizes.expand(batch, -1, -1),
            mask=self.mask.expand(batch, -1),
        )

    def rotated_about_z(self, rotation: torch.Tensor) -> EnvironmentTensors:
        """Batched environments turned by ``rotation`` ``[B, 3, 3]`` (a rotation about z)."""
        return EnvironmentTensors(
            kinds=self.kinds,
            centers=torch.einsum("bij,bej->bei", rotation, self.centers),
            rotations=torch.einsum("bij,bejk->beik", rotation, self.rotations),
            half_sizes=self.half_sizes,
            mask=self.mask,
        )


def environment_tensors(
    course: Course | None, flat_ground_only: bool = False, surfaces: int | None = None
) -> EnvironmentTensors:
    """The surfaces of ``course`` (just the plane if ``flat_ground_only`` or no course).

    ``surfaces`` pads (with masked rows) to a fixed count so that courses batch together.
    A course with terrain is refused: the GNN's contact features do not read a heightfield
    yet (``model.terrain_contact`` computes them; wiring them in is the next step), and a
    model that silently saw level ground there would mislead a planner.
    """
    if course is not None and course.terrain is not None and not flat_ground_only:
        raise UserError(
            f"course {course.name} has terrain, which the GNN does not model yet; "
            "use the MuJoCo oracle (oracle-mppi) or the primitives there"
        )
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
    )


def stack_environments(environments: list[EnvironmentTensors]) -> EnvironmentTensors:
    """Batch environments of equal surface count ``[B, E, ...]``."""
    return EnvironmentTensors(
        kinds=torch.stack([e.kinds for e in environments]),
        centers=torch.stack([e.centers for e in environments]),
        rotations=torch.stack([e.rotations for e in environments]),
        half_sizes=torch.stack([e.half_sizes for e in environments]),
        mask=torch.stack([e.mask for e in environments]),
    )
