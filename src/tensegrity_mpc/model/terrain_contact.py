"""Differentiable contact with a heightfield (rough terrain), in PyTorch.

The terrain is ``z = h(x, y)``, bilinear between samples ``heights [R, C]`` (m) at
``origin + (column, row) x resolution`` (``courses.terrain.Heightfield``; MuJoCo
triangulates the same samples). Conventions as ``model.contact``: ``Contact`` with the
signed ``distance`` (negative when penetrating), the unit ``normal`` from the terrain
towards the shape, ``point_a`` on the shape and ``point_b`` on the terrain; batched over
leading dimensions.

The closest terrain point of a point ``p`` is found by a fixed number of projections:
start under ``p``; at the current surface point ``s`` (normal ``n``, from the surface
gradient), the signed distance is ``n . (p - s)``, and the next estimate is the surface
point under ``p - (n . (p - s)) n``. For terrain whose features are wider than the gap
(bumps tens of centimetres wide, contact features within 10 cm) this converges in two or
three steps; gradients flow through the final one. A capsule (a rod) takes the lowest of
``CAPSULE_SAMPLES`` points along its axis, refined by a parabola through that sample and
its neighbours.
"""

from __future__ import annotations

import numpy as np
import torch

from tensegrity_mpc.model.contact import Contact

PROJECTIONS = 3  # closest-point refinements (measured: 2 already within 0.1 mm, see tests)
CAPSULE_SAMPLES = 17  # points along a capsule's axis: 2 cm apart on a 0.33 m rod


class TerrainTensors:
    """A heightfield as tensors: ``heights [R, C]`` (m), ``origin`` ``[2]`` (m),
    ``resolution`` (m)."""

    def __init__(self, heights: torch.Tensor, origin: torch.Tensor, resolution: float) -> None:
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError("heights must be [R, C] with R, C >= 2")
        self.heights, self.origin, self.resolution = heights, origin, float(resolution)

    @classmethod
    def from_heightfield(cls, field, dtype=torch.float32, device="cpu") -> TerrainTensors:
        """From a ``courses.terrain.Heightfield``."""
        return cls(
            torch.as_tensor(np.array(field.heights), dtype=dtype, device=device),
            torch.as_tensor(field.origin, dtype=dtype, device=device),
            field.resolution,
        )

    def surface(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Height ``[...]`` (m) and gradient ``[..., 2]`` (dh/dx, dh/dy) at plane points
        ``xy [..., 2]`` (m); beyond the samples the edge cells are extended."""
        rows, columns = self.heights.shape
        grid = (xy - self.origin) / self.resolution
        cell = torch.stack(
            [
                grid[..., 0].detach().floor().clamp(0, columns - 2),
                grid[..., 1].detach().floor().clamp(0, rows - 2),
            ],
            dim=-1,
        )
        fraction = grid - cell  # differentiable in xy; the cell index is not (piecewise)
        c0, r0 = cell[..., 0].long(), cell[..., 1].long()
        h00 = self.heights[r0, c0]
        h01 = self.heights[r0, c0 + 1]
        h10 = self.heights[r0 + 1, c0]
        h11 = self.heights[r0 + 1, c0 + 1]
        u, v = fraction[..., 0], fraction[..., 1]
        height = h00 * (1 - u) * (1 - v) + h01 * u * (1 - v) + h10 * (1 - u) * v + h11 * u * v
        dh_du = (h01 - h00) * (1 - v) + (h11 - h10) * v
        dh_dv = (h10 - h00) * (1 - u) + (h11 - h01) * u
        return height, torch.stack([dh_du, dh_dv], dim=-1) / self.resolution


def _normal(gradient: torch.Tensor) -> torch.Tensor:
    """Unit upward normal ``[..., 3]`` of ``z = h`` from its gradient ``[..., 2]``."""
    normal = torch.cat([-gradient, torch.ones_like(gradient[..., :1])], dim=-1)
    return normal / torch.sqrt((normal * normal).sum(-1, keepdim=True))


def point_terrain(point: torch.Tensor, terrain: TerrainTensors) -> Contact:
    """A point ``[..., 3]`` against the terrain (see the module docstring)."""
    xy = point[..., :2]
    for _ in range(PROJECTIONS):
        height, gradient = terrain.surface(xy)
        normal = _normal(gradient)
        surface = torch.cat([xy, height.unsqueeze(-1)], dim=-1)
        distance = ((point - surface) * normal).sum(-1)
        xy = (point - distance.unsqueeze(-1) * normal)[..., :2]
    height, gradient = terrain.surface(xy)
    normal = _normal(gradient)
    surface = torch.cat([xy, height.unsqueeze(-1)], dim=-1)
    distance = ((point - surface) * normal).sum(-1)
    return Contact(distance, normal, point, surface)


def sphere_terrain(center: torch.Tensor, radius: torch.Tensor, terrain: TerrainTensors) -> Contact:
    """A sphere (``center [..., 3]``, ``radius [...]``, m) against the terrain."""
    contact = point_terrain(center, terrain)
    point_a = center - radius.unsqueeze(-1) * contact.normal
    return Contact(contact.distance - radius, contact.normal, point_a, contact.point_b)


def capsule_terrain(
    a0: torch.Tensor, a1: torch.Tensor, radius: torch.Tensor, terrain: TerrainTensors
) -> Contact:
    """A capsule (axis ``a0 -> a1`` ``[..., 3]``, ``radius [...]``, m) against the terrain:
    the axis point nearest the terrain (the lowest of ``CAPSULE_SAMPLES``, refined by a
    parabola through it and its neighbours), then as a sphere there."""
    steps = torch.linspace(0.0, 1.0, CAPSULE_SAMPLES, dtype=a0.dtype, device=a0.device)
    points = a0.unsqueeze(-2) + steps[:, None] * (a1 - a0).unsqueeze(-2)  # [..., S, 3]
    with torch.no_grad():
        distances = point_terrain(points, terrain).distance  # [..., S]
        best = distances.argmin(dim=-1, keepdim=True)
        inner = best.clamp(1, CAPSULE_SAMPLES - 2)
        left = distances.gather(-1, inner - 1)
        middle = distances.gather(-1, inner)
        right = distances.gather(-1, inner + 1)
        curvature = left - 2 * middle + right
        # The parabola's vertex, within one sample of the middle; a flat or concave
        # triple keeps the lowest sample.
        offset = torch.where(
            curvature > 1e-12,
            (0.5 * (left - right) / curvature.clamp(min=1e-12)).clamp(-1.0, 1.0),
            (best - inner).to(a0.dtype),
        )
        parameter = ((inner.to(a0.dtype) + offset) / (CAPSULE_SAMPLES - 1)).clamp(0.0, 1.0)
    point = a0 + parameter * (a1 - a0)
    return sphere_terrain(point, radius, terrain)
