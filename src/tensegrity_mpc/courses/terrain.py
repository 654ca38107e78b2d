"""Rough terrain: a course's ``[terrain]`` table and the heightfield it makes.

``[terrain]`` (TOML; lengths in metres, the slope in degrees, the unit people write)::

    [terrain]
    seed = 3             # the bumps' random draw
    amplitude = 0.05     # m, lowest to highest bump (before the slope)
    feature_size = 0.4   # m, the bumps' typical width (a Gaussian filter's 2 sigma)
    slope = 7.0          # degrees, the ground rises along +x (0: level)
    resolution = 0.025   # m between height samples

Or heights from a greyscale PNG (8 or 16 bit; black 0, white ``height_scale``), placed
over ``size`` metres from ``origin`` (its corner at the lowest x and y; the image's top
row is its far +y edge), sampled bilinearly onto the grid (beyond the image its edge
heights extend); ``amplitude`` then adds bumps on top and may be left out::

    [terrain]
    image = "hill.png"     # relative to the course file
    size = [5.0, 2.0]      # m along x and y the image covers
    origin = [-0.5, -1.0]  # m, default: the bounds' (xmin, ymin)
    height_scale = 0.2     # m, the height of white

The loader resolves ``image`` to an absolute path and records its SHA-256
(``image_sha256``), so a course stored in a dataset or result still names its ground,
and a changed image is refused rather than silently read.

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
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from tensegrity_mpc.errors import UserError

TERRAIN_MARGIN = 0.5  # m beyond the course bounds the heights extend (the robot is 0.33 m)
MAX_TERRAIN_SAMPLES = 1_000_000  # grid points: MuJoCo keeps them all, the XML spells them out
AMPLITUDE_MAX = 0.5  # m: bumps taller than the robot (0.2 m) are walls, not terrain
SLOPE_MAX = 30.0  # degrees: the robot cannot roll up a much steeper hill
SEED_MAX = 2**32 - 1
IMAGE_PIXELS_MAX = 4_000_000  # a terrain image's pixels (a 2000 x 2000 greyscale PNG)


class TerrainSpec(BaseModel):
    """A procedural heightfield (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    seed: int = Field(0, ge=0, le=SEED_MAX, description="the bumps' random draw")
    amplitude: float = Field(
        0.0, ge=0.0, le=AMPLITUDE_MAX, description="m, lowest to highest bump before the slope"
    )
    feature_size: float = Field(0.4, gt=0.0, le=100.0, description="m, the bumps' typical width")
    slope: float = Field(0.0, ge=-SLOPE_MAX, le=SLOPE_MAX, description="degrees, rise along +x")
    resolution: float = Field(0.025, ge=0.005, le=1.0, description="m between height samples")
    image: str | None = Field(None, max_length=4096, description="greyscale PNG of heights")
    size: tuple[float, float] | None = Field(None, description="m, the image's extent in x, y")
    origin: tuple[float, float] | None = Field(
        None, description="m, the image's corner at the lowest x, y (default: the bounds')"
    )
    height_scale: float | None = Field(
        None, gt=0.0, le=AMPLITUDE_MAX, description="m, the height of white in the image"
    )
    image_sha256: str | None = Field(
        None, pattern="^[0-9a-f]{64}$", description="set by the loader: the image's digest"
    )

    @model_validator(mode="after")
    def _one_ground(self) -> TerrainSpec:
        if self.image is None:
            if "amplitude" not in self.model_fields_set:
                raise ValueError("amplitude is required (or an image)")
            stray = [name for name in ("size", "origin", "height_scale") if getattr(self, name)]
            if stray:
                raise ValueError(f"{', '.join(stray)} only go with an image")
            return self
        if self.size is None or self.height_scale is None:
            raise ValueError("an image needs size = [x, y] (m) and height_scale (m)")
        if not all(0.0 < extent <= 1000.0 for extent in self.size):
            raise ValueError("size: both extents must be > 0 and <= 1000 m")
        if self.origin is not None and not all(abs(v) <= 1000.0 for v in self.origin):
            raise ValueError("origin: coordinates must be within 1000 m")
        return self

    def with_image_at(self, folder: Path) -> TerrainSpec:
        """This spec with ``image`` resolved against ``folder`` (a course file's) and its
        digest recorded; a missing, unreadable or colour image is refused in one line."""
        if self.image is None:
            return self
        path = Path(self.image).expanduser()
        if not path.is_absolute():
            path = (folder / path).resolve()
        read_terrain_image(path)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return self.model_copy(update={"image": str(path), "image_sha256": digest})


def read_terrain_image(path: Path, sha256: str | None = None) -> np.ndarray:
    """A greyscale PNG's pixels ``[rows, columns]`` scaled to [0, 1] (row 0 at the top);
    one-line errors for a missing, unreadable, colour or oversized image, or one whose
    digest is not ``sha256``."""
    import imageio.v3 as iio

    if not path.is_file():
        raise UserError(f"terrain image {path} does not exist")
    data = path.read_bytes()
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise UserError(f"terrain image {path} changed since its course was loaded")
    try:
        pixels = iio.imread(data, extension=".png", plugin="pillow")
    except Exception as error:  # imageio raises many kinds; all mean "not a PNG we read"
        raise UserError(f"terrain image {path}: not a readable PNG ({error})") from None
    if pixels.ndim == 3 and pixels.shape[-1] == 2:
        pixels = pixels[..., 0]  # grey plus alpha: the grey
    if pixels.ndim != 2:
        raise UserError(f"terrain image {path}: not greyscale (shape {pixels.shape})")
    if min(pixels.shape) < 2 or pixels.size > IMAGE_PIXELS_MAX:
        raise UserError(
            f"terrain image {path}: {pixels.shape[0]} x {pixels.shape[1]} pixels; need at "
            f"least 2 x 2 and at most {IMAGE_PIXELS_MAX:,}"
        )
    if pixels.dtype.kind not in "ui":
        raise UserError(f"terrain image {path}: pixels of type {pixels.dtype}, not integers")
    return pixels.astype(float) / float(np.iinfo(pixels.dtype).max)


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
    x = origin[0] + np.arange(columns) * spec.resolution
    y = origin[1] + np.arange(rows) * spec.resolution
    heights = np.zeros((rows, columns))
    if spec.amplitude > 0:
        noise = np.random.default_rng(spec.seed).standard_normal((rows, columns))
        sigma = spec.feature_size / 2.0 / spec.resolution
        smooth = gaussian_filter(noise, sigma=sigma, mode="wrap")
        span = float(smooth.max() - smooth.min())
        if span > 0:
            heights += (smooth - smooth.min()) / span * spec.amplitude
    if spec.image is not None:
        heights += _image_heights(spec, bounds, x, y)
    heights += (math.tan(math.radians(spec.slope)) * (x - bounds[0]))[None, :]
    heights.setflags(write=False)
    return Heightfield(origin=origin, resolution=spec.resolution, heights=heights)


def _image_heights(
    spec: TerrainSpec, bounds: tuple[float, float, float, float], x: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """The image's heights (m) at grid columns ``x`` and rows ``y`` (bilinear between
    pixel centres spread over ``size``; the image's edges extend beyond it)."""
    pixels = read_terrain_image(Path(spec.image), spec.image_sha256) * spec.height_scale
    image_rows, image_columns = pixels.shape
    corner = spec.origin if spec.origin is not None else (bounds[0], bounds[2])
    u = np.clip((x - corner[0]) / spec.size[0] * (image_columns - 1), 0, image_columns - 1)
    # Row 0 of the image is its top: the far +y edge.
    v = np.clip((1.0 - (y - corner[1]) / spec.size[1]) * (image_rows - 1), 0, image_rows - 1)
    c0 = np.minimum(np.floor(u).astype(int), image_columns - 2)
    r0 = np.minimum(np.floor(v).astype(int), image_rows - 2)
    fu, fv = (u - c0)[None, :], (v - r0)[:, None]
    rows, columns = r0[:, None], c0[None, :]
    return (
        pixels[rows, columns] * (1 - fu) * (1 - fv)
        + pixels[rows, columns + 1] * fu * (1 - fv)
        + pixels[rows + 1, columns] * (1 - fu) * fv
        + pixels[rows + 1, columns + 1] * fu * fv
    )
