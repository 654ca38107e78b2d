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
#: Refinements while searching a capsule's axis for its lowest point: ranking the samples
#: needs less than the final distance (benchmarks/terrain_contact_accuracy.py prints the
#: same capsule errors with 1 as with 3: at most 0.003 mm on rough, 0.009 on rough_hill).
SEARCH_PROJECTIONS = 1


class TerrainTensors:
    """A heightfield as tensors, alone or batched.

    Alone: ``heights [R, C]`` (m), ``origin [2]`` (m), ``resolution`` (m), shared by every
    query. Batched (a training batch mixes courses): ``heights [B, R, C]`` padded to one
    grid, ``origin [B, 2]``, ``resolution [B]``, ``sizes [B, 2]`` the real (rows, columns)
    of each sample's grid (padding is never read), and queries ``[B, ..., 3]`` whose first
    dimension is the sample. ``rotation`` ``[B, 3, 3]`` (or ``[3, 3]``), world from the
    terrain's frame, is the turn about z of the training augmentation: the heights cannot
    turn, so queries are turned back into the terrain's frame instead and the normals and
    surface points out again.
    """

    def __init__(
        self,
        heights: torch.Tensor,
        origin: torch.Tensor,
        resolution: float | torch.Tensor,
        sizes: torch.Tensor | None = None,
        rotation: torch.Tensor | None = None,
    ) -> None:
        if heights.ndim not in (2, 3) or min(heights.shape[-2:]) < 2:
            raise ValueError("heights must be [R, C] or [B, R, C] with R, C >= 2")
        if sizes is None:
            rows, columns = heights.shape[-2:]
            sizes = torch.tensor([rows, columns], device=heights.device)
            if heights.ndim == 3:
                sizes = sizes.expand(heights.shape[0], 2)
        self.heights, self.origin, self.sizes, self.rotation = heights, origin, sizes, rotation
        self.resolution = resolution if isinstance(resolution, torch.Tensor) else float(resolution)
        if heights.ndim == 3 and not isinstance(self.resolution, torch.Tensor):
            self.resolution = heights.new_full((heights.shape[0],), self.resolution)
        # Alone (the MPPI's case, at every model call): each cell's bilinear coefficients
        # ``h = a + b u + c v + d u v`` in one table, so that a lookup is one gather, not four.
        self._cells = None
        if heights.ndim == 2:
            h00, h01 = heights[:-1, :-1], heights[:-1, 1:]
            h10, h11 = heights[1:, :-1], heights[1:, 1:]
            self._cells = torch.stack(
                [h00, h01 - h00, h10 - h00, h11 - h10 - h01 + h00], dim=-1
            ).reshape(-1, 4)

    @property
    def batched(self) -> bool:
        return self.heights.ndim == 3

    @classmethod
    def from_heightfield(cls, field, dtype=torch.float32, device="cpu") -> TerrainTensors:
        """From a ``courses.terrain.Heightfield``."""
        return cls(
            torch.as_tensor(np.array(field.heights), dtype=dtype, device=device),
            torch.as_tensor(field.origin, dtype=dtype, device=device),
            field.resolution,
        )

    @classmethod
    def level(cls, dtype=torch.float32, device="cpu") -> TerrainTensors:
        """The plane z = 0 as a 2 x 2 grid (a level course's row in a mixed batch): the
        plane's distances and normals, the end caps' to the bit, the rods' within float
        rounding (the capsule's axis point comes from a search)."""
        heights = torch.zeros(2, 2, dtype=dtype, device=device)
        return cls(heights, torch.zeros(2, dtype=dtype, device=device), 1.0)

    def to(self, device: torch.device | str, dtype: torch.dtype) -> TerrainTensors:
        resolution = self.resolution
        if isinstance(resolution, torch.Tensor):
            resolution = resolution.to(device, dtype)
        return TerrainTensors(
            self.heights.to(device, dtype),
            self.origin.to(device, dtype),
            resolution,
            self.sizes.to(device),
            None if self.rotation is None else self.rotation.to(device, dtype),
        )

    def batch(self, size: int) -> TerrainTensors:
        """This terrain for ``size`` samples (a view when alone; itself when batched)."""
        if self.batched:
            return self
        return TerrainTensors(
            self.heights.expand(size, -1, -1),
            self.origin.expand(size, 2),
            self.resolution,  # spread over the samples by the constructor
            self.sizes.expand(size, 2),
            None if self.rotation is None else self.rotation.expand(size, 3, 3),
        )

    def rotated_about_z(self, rotation: torch.Tensor) -> TerrainTensors:
        """Turned by ``rotation`` ``[B, 3, 3]`` about z (batched from then on)."""
        terrain = self.batch(rotation.shape[0])
        rotation = rotation.to(self.heights.device, self.heights.dtype)
        turned = rotation if terrain.rotation is None else rotation @ terrain.rotation
        return TerrainTensors(
            terrain.heights, terrain.origin, terrain.resolution, terrain.sizes, turned
        )

    @staticmethod
    def _per_sample(values: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Per-sample ``values [B, *tail]`` shaped ``[B, 1, ..., 1, *tail]`` to broadcast
        over queries whose shape, less components, is ``points [B, ...]``."""
        ones = (1,) * (points.ndim - 1)
        return values.reshape(values.shape[:1] + ones + values.shape[1:])

    def surface(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Height ``[...]`` (m) and gradient ``[..., 2]`` (dh/dx, dh/dy) at plane points
        ``xy [..., 2]`` (m) of the terrain's frame; beyond the samples the edge cells are
        extended."""
        if not self.batched:
            return self._surface_alone(xy)
        origin = self._per_sample(self.origin, xy[..., 0])
        resolution = self._per_sample(self.resolution, xy[..., 0])
        last_column = self._per_sample(self.sizes[:, 1] - 2, xy[..., 0])
        last_row = self._per_sample(self.sizes[:, 0] - 2, xy[..., 0])
        grid = (xy - origin) / resolution.unsqueeze(-1)
        detached = grid.detach().floor().clamp(min=0)
        cell = torch.stack(
            [
                torch.minimum(detached[..., 0], last_column.to(grid)),
                torch.minimum(detached[..., 1], last_row.to(grid)),
            ],
            dim=-1,
        )
        fraction = grid - cell  # differentiable in xy; the cell index is not (piecewise)
        c0, r0 = cell[..., 0].long(), cell[..., 1].long()
        h00, h01, h10, h11 = self._corners(r0, c0)
        u, v = fraction[..., 0], fraction[..., 1]
        height = h00 * (1 - u) * (1 - v) + h01 * u * (1 - v) + h10 * (1 - u) * v + h11 * u * v
        dh_du = (h01 - h00) * (1 - v) + (h11 - h10) * v
        dh_dv = (h10 - h00) * (1 - u) + (h11 - h01) * u
        gradient = torch.stack([dh_du, dh_dv], dim=-1) / resolution.unsqueeze(-1)
        return height, gradient

    def _surface_alone(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``surface`` of an unbatched terrain, from the coefficient table."""
        rows, columns = self.heights.shape
        grid = (xy - self.origin) / self.resolution
        cell = grid.detach().floor()
        column = cell[..., 0].clamp(0, columns - 2)
        row = cell[..., 1].clamp(0, rows - 2)
        u, v = grid[..., 0] - column, grid[..., 1] - row
        index = (row * (columns - 1) + column).long()
        a, b, c, d = (
            self._cells.index_select(0, index.reshape(-1)).reshape(*index.shape, 4).unbind(-1)
        )
        height = a + b * u + (c + d * u) * v
        gradient = torch.stack([b + d * v, c + d * u], dim=-1) / self.resolution
        return height, gradient

    def _corners(self, r0: torch.Tensor, c0: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The heights at the four corners of cells ``(r0, c0)`` ``[B, ...]`` (batched)."""
        batch, _, columns = self.heights.shape
        flat = self.heights.reshape(batch, -1)
        index = (r0 * columns + c0).reshape(batch, -1)
        return tuple(
            flat.gather(1, index + offset).reshape(r0.shape)
            for offset in (0, 1, columns, columns + 1)
        )

    def to_terrain_frame(self, points: torch.Tensor) -> torch.Tensor:
        """World points ``[B, ..., 3]`` in the terrain's frame (turned back)."""
        if self.rotation is None:
            return points
        rotation = self._rotation_for(points)
        return (rotation.transpose(-1, -2) @ points.unsqueeze(-1)).squeeze(-1)

    def to_world(self, vectors: torch.Tensor) -> torch.Tensor:
        """Terrain-frame points or directions ``[B, ..., 3]`` in the world."""
        if self.rotation is None:
            return vectors
        return (self._rotation_for(vectors) @ vectors.unsqueeze(-1)).squeeze(-1)

    def _rotation_for(self, like: torch.Tensor) -> torch.Tensor:
        if self.rotation.ndim == 2:
            return self.rotation
        return self._per_sample(self.rotation, like[..., 0])


def _normal(gradient: torch.Tensor) -> torch.Tensor:
    """Unit upward normal ``[..., 3]`` of ``z = h`` from its gradient ``[..., 2]``."""
    normal = torch.cat([-gradient, torch.ones_like(gradient[..., :1])], dim=-1)
    return normal / torch.sqrt((normal * normal).sum(-1, keepdim=True))


def point_terrain(
    point: torch.Tensor, terrain: TerrainTensors, projections: int = PROJECTIONS
) -> Contact:
    """A point ``[..., 3]`` against the terrain (see the module docstring), after
    ``projections`` refinements."""
    world_point = point
    point = terrain.to_terrain_frame(point)
    xy = point[..., :2]
    for _ in range(projections):
        height, gradient = terrain.surface(xy)
        normal = _normal(gradient)
        surface = torch.cat([xy, height.unsqueeze(-1)], dim=-1)
        distance = ((point - surface) * normal).sum(-1)
        xy = (point - distance.unsqueeze(-1) * normal)[..., :2]
    height, gradient = terrain.surface(xy)
    normal = _normal(gradient)
    surface = torch.cat([xy, height.unsqueeze(-1)], dim=-1)
    distance = ((point - surface) * normal).sum(-1)
    return Contact(distance, terrain.to_world(normal), world_point, terrain.to_world(surface))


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
        distances = point_terrain(points, terrain, SEARCH_PROJECTIONS).distance  # [..., S]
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
