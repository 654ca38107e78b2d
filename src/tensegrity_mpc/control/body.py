"""What the navigation cost knows of the robot's body: its end caps against the course's
walls and ceilings, and which way it rolls.

The wavefront cost reads the centre of mass alone, on a map whose walls are inflated by a
fixed footprint; these two terms read the predicted end caps ``[M, T, 6, 3]`` (m):

- ``BodyClearance.penetration``: how far each end cap (a sphere of the end-cap radius)
  reaches into the course's real boxes, by the exact signed distance to each oriented
  box, summed over the end caps: ``[M, T]`` (m). Touching a wall costs nothing, so a plan
  may lean on a wall and slide along it; pushing into it does.
- ``misalignment``: ``1 - |cos|`` of the angle between the robot's heading (it rolls along
  its heading, either way) and the cost map's descent direction at its CoM (or that
  angle over 90 degrees: ``heading_measure = "angle"``): ``[M, T]``, 0 when it rolls
  straight down the wavefront, 1 when it faces across it. Turning on the
  spot takes the primitives seconds; this is what tells MPPI that.
"""

from __future__ import annotations

from typing import get_args

import numpy as np
import torch

from tensegrity_mpc.control.settings import HeadingMeasure
from tensegrity_mpc.courses import Course

#: Box kinds the body must not push into (the ground is not a box).
BODY_BOX_KINDS = ("wall", "ceiling")


class BodyClearance:
    """End caps against the walls and ceilings of ``course`` (``end_cap_radius`` m)."""

    def __init__(self, course: Course, end_cap_radius: float) -> None:
        boxes = [box for box in course.boxes if box.kind in BODY_BOX_KINDS]
        self.end_cap_radius = end_cap_radius
        self.count = len(boxes)
        # [B, 3], [B, 3, 3] (world from box), [B, 3]
        self._centers = np.array([box.center for box in boxes], dtype=float).reshape(-1, 3)
        self._rotations = np.array([box.rotation() for box in boxes], dtype=float).reshape(-1, 3, 3)
        self._half_sizes = np.array([box.half_size for box in boxes], dtype=float).reshape(-1, 3)
        self._tensors: dict = {}

    def _boxes(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        key = (like.dtype, like.device)
        if key not in self._tensors:
            self._tensors[key] = tuple(
                torch.as_tensor(array, dtype=like.dtype, device=like.device)
                for array in (self._centers, self._rotations, self._half_sizes)
            )
        return self._tensors[key]

    def signed_distances(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (m, negative inside) of points ``[..., 3]`` to each box ``[..., B]``."""
        centers, rotations, half_sizes = self._boxes(points)
        flat = points.reshape(-1, 3)
        # One box at a time: [N, 3] @ [3, 3] is 2.5x faster than one einsum over every box
        # (measured, 153,600 points, 4 boxes, one thread).
        columns = [
            _box_distance((flat - centers[k]) @ rotations[k], half_sizes[k])
            for k in range(self.count)
        ]
        return torch.stack(columns, dim=-1).reshape(*points.shape[:-1], self.count)

    def penetration(self, end_caps: torch.Tensor, stride: int = 1) -> torch.Tensor:
        """Total depth (m) by which the end caps ``[M, T, 6, 3]`` reach into the boxes, at
        every ``stride``-th step (from step ``stride - 1``): ``[M, T // stride]``
        (0 for a course without walls or ceilings)."""
        end_caps = end_caps[:, stride - 1 :: stride]
        if self.count == 0:
            return end_caps.new_zeros(end_caps.shape[:-2])
        depth = (self.end_cap_radius - self.signed_distances(end_caps)).clamp(min=0.0)
        return depth.sum(dim=(-1, -2))


def _box_distance(local: torch.Tensor, half_size: torch.Tensor) -> torch.Tensor:
    """Signed distance (m) of box-frame points ``[N, 3]`` to a box of ``half_size`` ``[3]``."""
    excess = local.abs() - half_size  # > 0 outside along an axis
    return excess.clamp(min=0.0).norm(dim=-1) + excess.max(dim=-1).values.clamp(max=0.0)


def heading_vectors(end_caps: torch.Tensor) -> torch.Tensor:
    """Unit headings ``[..., 2]`` from end caps ``[..., 6, 3]``: the normalised mean rod axis
    projected on the ground, turned +90 degrees about z (as ``geometry.heading_vector``)."""
    axes = end_caps[..., 1::2, :] - end_caps[..., 0::2, :]
    axes = axes / axes.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    planar = axes.mean(dim=-2)[..., :2]
    planar = planar / planar.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return torch.stack([-planar[..., 1], planar[..., 0]], dim=-1)


HEADING_MEASURES = get_args(HeadingMeasure)


def misalignment(
    end_caps: torch.Tensor, descent: torch.Tensor, measure: HeadingMeasure = "cosine"
) -> torch.Tensor:
    """``1 - |heading . descent|`` (``measure="cosine"``) or the angle between the rolling
    axis and the descent over pi / 2 (``"angle"``), in [0, 1], ``[...]``, for end caps
    ``[..., 6, 3]`` and unit descent directions ``[..., 2]`` (0 where the descent is
    undefined: a zero vector). The robot rolls either way along its heading, so both
    measure the angle to the nearer of the two directions (at most 90 degrees)."""
    return measured_misalignment(descent_cosine(end_caps, descent), descent, measure)


def descent_cosine(end_caps: torch.Tensor, descent: torch.Tensor) -> torch.Tensor:
    """``|heading . descent|`` ``[...]`` for end caps ``[..., 6, 3]`` and descent directions
    ``[..., 2]``: what both measures of ``misalignment`` are made from (computed once
    where a caller needs both)."""
    return (heading_vectors(end_caps) * descent).sum(dim=-1).abs()


def measured_misalignment(
    cosine: torch.Tensor, descent: torch.Tensor, measure: HeadingMeasure = "cosine"
) -> torch.Tensor:
    """``misalignment`` from ``descent_cosine``'s ``|cos|`` ``[...]`` and the descent
    directions ``[..., 2]`` it was taken against."""
    if measure not in HEADING_MEASURES:
        raise ValueError(f"heading measure must be one of {HEADING_MEASURES}, got {measure!r}")
    defined = descent.norm(dim=-1) > 0.5
    if measure == "angle":
        # MPPI only ranks samples by this, it never differentiates it (arccos's slope is
        # infinite where the heading meets the descent).
        value = torch.arccos(cosine.clamp(max=1.0)) / (torch.pi / 2)
    else:
        value = 1.0 - cosine
    return torch.where(defined, value, torch.zeros_like(cosine))
