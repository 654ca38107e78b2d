"""The course file format (TOML), validated with pydantic.

Lengths in metres; ``start.heading`` in radians; box ``euler`` angles in degrees (the
unit people write), MuJoCo's default ``xyz`` intrinsic convention.

Limits (each refused with the limit named; ``tensegrity-mpc`` states them in its README):
every number finite; names a plain word (``NAME_PATTERN``: letters, digits, ``_ . -``, at
most 64 characters), since names become file and MJCF names; coordinates within
``COORDINATE_LIMIT`` of the origin; box half sizes within (0, ``COORDINATE_LIMIT``];
``time_limit`` within (0, ``TIME_LIMIT_MAX``]; at most ``MAX_BOXES`` boxes; an optional
``[terrain]`` table (``courses.terrain``: bump amplitude, feature size, slope in degrees,
resolution) of at most ``MAX_TERRAIN_SAMPLES`` height samples over the bounds.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from tensegrity_mpc.courses.terrain import (
    MAX_TERRAIN_SAMPLES,
    Heightfield,
    TerrainSpec,
    make_heightfield,
    sample_counts,
)

BoxKind = Literal["wall", "ramp", "ceiling", "floor"]

#: Names become file names (pictures, run folders) and MJCF names: a plain word only, so
#: that no name can climb out of a folder (no ``/``, ``\``, leading dot) or break the XML.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
COORDINATE_LIMIT = 100.0  # m: every coordinate and half size (a course is a few metres)
TIME_LIMIT_MAX = 86400.0  # s: one day of simulated time
GOAL_RADIUS_MAX = 10.0  # m
MAX_BOXES = 100  # every robot node meets every box at every GNN step: 0.41 s per rollout
HEADING_LIMIT = 2 * np.pi  # rad
EULER_LIMIT = 360.0  # degrees

Coordinate = Annotated[float, Field(ge=-COORDINATE_LIMIT, le=COORDINATE_LIMIT)]
Name = Annotated[str, Field(pattern=NAME_PATTERN)]


class _Strict(BaseModel):
    # allow_inf_nan=False: NaN and infinities are refused wherever a number is read.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Start(_Strict):
    x: Coordinate
    y: Coordinate
    heading: float = Field(
        ge=-HEADING_LIMIT, le=HEADING_LIMIT, description="rad, direction the robot rolls towards"
    )


class Goal(_Strict):
    x: Coordinate
    y: Coordinate
    radius: float = Field(
        gt=0.0, le=GOAL_RADIUS_MAX, description="m; success when the CoM is within it"
    )


class Box(_Strict):
    """A static box obstacle or surface."""

    name: Name
    kind: BoxKind
    center: tuple[Coordinate, Coordinate, Coordinate]
    half_size: tuple[float, float, float]
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("half_size")
    @classmethod
    def _positive_half_size(cls, value: tuple[float, float, float]) -> tuple[float, ...]:
        if any(v <= 0.0 for v in value):
            raise ValueError("every half_size must be > 0")
        if any(v > COORDINATE_LIMIT for v in value):
            raise ValueError(f"every half_size must be <= {COORDINATE_LIMIT:g} m")
        return value

    @field_validator("euler")
    @classmethod
    def _sane_angles(cls, value: tuple[float, float, float]) -> tuple[float, ...]:
        if any(abs(v) > EULER_LIMIT for v in value):
            raise ValueError(f"every euler angle must be within +-{EULER_LIMIT:g} degrees")
        return value

    def rotation(self) -> np.ndarray:
        """World-from-box rotation matrix ``[3, 3]`` (intrinsic x-y-z Euler, as MuJoCo)."""
        return euler_xyz_to_matrix(np.deg2rad(np.asarray(self.euler)))

    def footprint_corners(self) -> np.ndarray:
        """The box's 8 corners projected to the ground plane, ``[8, 2]`` (m)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        corners = (signs * np.asarray(self.half_size)) @ self.rotation().T + self.center
        return corners[:, :2]

    def vertical_extent(
        self, x: float, y: float, margin: float = 0.0
    ) -> tuple[float, float] | None:
        """Lowest and highest z (m) of the (inflated) box on the vertical line through (x, y).

        ``None`` when the line misses the box.
        """
        rotation = self.rotation()
        half = np.asarray(self.half_size) + margin
        # Points on the vertical line in box coordinates: p(z) = a + z * b.
        a = rotation.T @ (np.array([x, y, 0.0]) - np.asarray(self.center))
        b = rotation.T @ np.array([0.0, 0.0, 1.0])
        low, high = -np.inf, np.inf
        for axis in range(3):
            if abs(b[axis]) < 1e-12:
                if abs(a[axis]) > half[axis]:
                    return None
                continue
            t0 = (-half[axis] - a[axis]) / b[axis]
            t1 = (half[axis] - a[axis]) / b[axis]
            low, high = max(low, min(t0, t1)), min(high, max(t0, t1))
        return (float(low), float(high)) if low <= high else None

    def contains_xy(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether the vertical line through (x, y) passes through the (inflated) box."""
        return self.vertical_extent(x, y, margin) is not None


def euler_xyz_to_matrix(angles: np.ndarray) -> np.ndarray:
    """Rotation matrix of intrinsic x, then y, then z rotations (MuJoCo's ``eulerseq="xyz"``)."""
    cx, cy, cz = np.cos(angles)
    sx, sy, sz = np.sin(angles)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rx @ ry @ rz


class Course(_Strict):
    """A navigation course: bounds, start pose, goal and static boxes."""

    name: Name
    description: str = Field("", max_length=1000)
    time_limit: float = Field(gt=0.0, le=TIME_LIMIT_MAX, description="s")
    bounds: tuple[Coordinate, Coordinate, Coordinate, Coordinate] = Field(
        description="xmin, xmax, ymin, ymax (m)"
    )
    start: Start
    goal: Goal
    boxes: tuple[Box, ...] = Field((), max_length=MAX_BOXES)
    terrain: TerrainSpec | None = Field(None, description="rough ground (courses.terrain)")
    training: bool = Field(default=True, description="may be used to collect training data")

    @field_validator("bounds")
    @classmethod
    def _ordered_bounds(cls, value: tuple[float, float, float, float]) -> tuple[float, ...]:
        xmin, xmax, ymin, ymax = value
        if not (xmin < xmax and ymin < ymax):
            raise ValueError("need xmin < xmax and ymin < ymax")
        return value

    @model_validator(mode="after")
    def _terrain_within_limits(self) -> Course:
        if self.terrain is not None:
            rows, columns = sample_counts(self.terrain, self.bounds)
            if rows * columns > MAX_TERRAIN_SAMPLES:
                raise ValueError(
                    f"terrain: {rows} x {columns} height samples exceed {MAX_TERRAIN_SAMPLES:,}; "
                    "use a coarser resolution or smaller bounds"
                )
        return self

    def heightfield(self) -> Heightfield | None:
        """The terrain's heights (``None`` on level ground)."""
        return None if self.terrain is None else make_heightfield(self.terrain, self.bounds)

    def ground_height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Height (m) of the ground itself at plane points (0 without terrain; boxes not
        counted)."""
        field = self.heightfield()
        if field is None:
            return np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)
        return field.height_at(x, y)

    @model_validator(mode="after")
    def _start_and_goal_are_reachable_places(self) -> Course:
        names = [box.name for box in self.boxes]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"box names must be unique, repeated: {', '.join(duplicates)}")
        for label, point in (("start", self.start), ("goal", self.goal)):
            if not self.inside_bounds(point.x, point.y):
                raise ValueError(f"{label} ({point.x}, {point.y}) is outside the bounds")
            for box in self.boxes:
                if box.kind == "wall" and box.contains_xy(point.x, point.y):
                    raise ValueError(f"{label} ({point.x}, {point.y}) is inside box {box.name!r}")
        return self

    def inside_bounds(self, x: float, y: float) -> bool:
        xmin, xmax, ymin, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax
