"""Rough terrain: a course's ``[terrain]`` table and the heightfield it makes.

``[terrain]`` (TOML; lengths in metres, the slope in degrees, the unit people write)::

    [terrain]
    seed = 3             # the bumps' random draw
    amplitude = 0.05     # m, lowest to highest bump (before the slope)
    feature_size = 0.4   # m, the bumps' typical width (a Gaussian filter's 2 sigma)
    slope = 7.0          # degrees, the ground rises along +x (0: level)
    resolution = 0.025   # m between height samples

The heights are sampled on a grid over the course's bounds plus ``TERRAIN_MARGIN``:
seeded white noise, smoothed by a Gaussian of ``feature_size / 2`` standard deviation,
rescaled to ``[0, amplitude]``, plus ``tan(slope) (x - xmin)``. ``Heightfield`` holds the
grid (``heights[row, column]``, rows along +y from the grid's ``origin``); MuJoCo gets the
same samples as an ``hfield`` (``sim.mjcf``), so the simulator, the learned model's
contact features and the cost map all read one surface. Between samples a ``Heightfield``
interpolates bilinearly; MuJoCo triangulates each cell, which differs by well under a
millimetre for bumps many cells wide.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

TERRAIN_MARGIN = 0.5  # m beyond the course bounds the heights extend (the robot is 0.33 m)
MAX_TERRAIN_SAMPLES = 1_000_000  # grid points: MuJoCo keeps them all, the XML spells them out
AMPLITUDE_MAX = 0.5  # m: bumps taller than the robot (0.2 m) are walls, not terrain
SLOPE_MAX = 30.0  # degrees: the robot cannot roll up a much steeper hill
SEED_MAX = 2**32 - 1


class TerrainSpec(BaseModel):
    """A procedural heightfield (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    seed: int = Field(0, ge=0, le=SEED_MAX, description="the bumps' random draw")
    amplitude: float = Field(
        ge=0.0, le=AMPLITUDE_MAX, description="m, lowest to highest bump before the slope"
    )
    feature_size: float = Field(0.4, gt=0.0, le=100.0, description="m, the bumps' typical width")
    slope: float = Field(0.0, ge=-SLOPE_MAX, le=SLOPE_MAX, description="degrees, rise along +x")
    resolution: float = Field(0.025, ge=0.005, le=1.0, description="m between height samples")


@dataclass(frozen=True, eq=False)
class Heightfield:
    """Heights ``[rows, columns]`` (m) at ``origin + (column, row) x resolution`` (m)."""

    origin: tuple[float, float]
    resolution: float
    heights: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """xmin, xmax, ymin, ymax (m) of the samples."""
        rows, columns = self.shape
        x0, y0 = self.origin
        return x0, x0 + (columns - 1) * self.resolution, y0, y0 + (rows - 1) * self.resolution

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Bilinear height (m) at plane points ``x``, ``y`` (any equal shapes); points
        beyond the samples take the nearest edge's height."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        rows, columns = self.shape
        u = np.clip((x - self.origin[0]) / self.resolution, 0.0, columns - 1.0)
        v = np.clip((y - self.origin[1]) / self.resolution, 0.0, rows - 1.0)
        c0 = np.minimum(np.floor(u).astype(int), columns - 2)
        r0 = np.minimum(np.floor(v).astype(int), rows - 2)
        fu, fv = u - c0, v - r0
        h = self.heights
        return (
            h[r0, c0] * (1 - fu) * (1 - fv)
            + h[r0, c0 + 1] * fu * (1 - fv)
            + h[r0 + 1, c0] * (1 - fu) * fv
            + h[r0 + 1, c0 + 1] * fu * fv
        )

    def dense_distance(self, point: np.ndarray, reach: float = 0.12, samples: int = 241) -> float:
        """Distance (m) from ``point [3]`` to the surface, by brute force: the nearest of
        ``samples x samples`` surface points within ``reach`` m in x and y (a reference
        for ``model.terrain_contact``; exact to about ``reach / samples``)."""
        x, y = np.meshgrid(
            np.linspace(point[0] - reach, point[0] + reach, samples),
            np.linspace(point[1] - reach, point[1] + reach, samples),
        )
        z = self.height_at(x, y)
        return float(np.sqrt((x - point[0]) ** 2 + (y - point[1]) ** 2 + (z - point[2]) ** 2).min())


def sample_counts(spec: TerrainSpec, bounds: tuple[float, float, float, float]) -> tuple[int, int]:
    """Rows and columns of the grid ``spec`` makes over ``bounds`` (plus the margin)."""
    xmin, xmax, ymin, ymax = bounds
    columns = math.ceil((xmax - xmin + 2 * TERRAIN_MARGIN) / spec.resolution) + 1
    rows = math.ceil((ymax - ymin + 2 * TERRAIN_MARGIN) / spec.resolution) + 1
    return rows, columns


@functools.lru_cache(maxsize=16)
def make_heightfield(spec: TerrainSpec, bounds: tuple[float, float, float, float]) -> Heightfield:
    """The heightfield of ``spec`` over ``bounds`` (xmin, xmax, ymin, ymax; m)."""
    from scipy.ndimage import gaussian_filter

    rows, columns = sample_counts(spec, bounds)
    origin = (bounds[0] - TERRAIN_MARGIN, bounds[2] - TERRAIN_MARGIN)
    noise = np.random.default_rng(spec.seed).standard_normal((rows, columns))
    smooth = gaussian_filter(noise, sigma=spec.feature_size / 2.0 / spec.resolution, mode="wrap")
    span = float(smooth.max() - smooth.min())
    bumps = (smooth - smooth.min()) / span * spec.amplitude if span > 0 else np.zeros_like(smooth)
    x = origin[0] + np.arange(columns) * spec.resolution
    rise = math.tan(math.radians(spec.slope)) * (x - bounds[0])
    heights = bumps + rise[None, :]
    heights.setflags(write=False)
    return Heightfield(origin=origin, resolution=spec.resolution, heights=heights)
