"""Key dimensions of a course, and their ratios to the robot's size."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from tensegrity_mpc.courses.schema import Box, Course


@dataclass(frozen=True)
class CourseSummary:
    """Numbers that say how hard a course is (m, unless stated)."""

    name: str
    description: str
    time_limit: float  # s
    area: tuple[float, float]  # x and y extent of the bounds
    straight_distance: float  # start to goal centre
    smallest_wall_gap: float | None  # narrowest opening between two walls that do not touch
    lowest_clearance: float | None  # smallest height of a ceiling's underside over the terrain
    steepest_slope: float | None  # degrees, of the ramps
    terrain: str | None = None  # the [terrain] table in words

    def lines(self, robot_width: float, robot_height: float) -> list[str]:
        """Human-readable lines, with ratios to the robot's resting width and height."""
        out = [
            f"{self.name}: {self.description}",
            f"  time limit {self.time_limit:.0f} s; area {self.area[0]:.2f} x {self.area[1]:.2f} m;"
            f" start to goal {self.straight_distance:.2f} m",
        ]
        if self.smallest_wall_gap is not None:
            out.append(
                f"  narrowest opening {self.smallest_wall_gap:.3f} m"
                f" = {self.smallest_wall_gap / robot_width:.2f} x robot width ({robot_width:.3f} m)"
            )
        if self.lowest_clearance is not None:
            out.append(
                f"  lowest clearance {self.lowest_clearance:.3f} m"
                f" = {self.lowest_clearance / robot_height:.2f} x resting height"
                f" ({robot_height:.3f} m)"
            )
        if self.steepest_slope is not None:
            out.append(f"  steepest ramp {self.steepest_slope:.1f} degrees")
        if self.terrain is not None:
            out.append(f"  terrain: {self.terrain}")
        return out


def _hull(box: Box) -> np.ndarray:
    corners = box.footprint_corners()
    return corners[ConvexHull(corners).vertices]


def _point_segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(point - a, ab) / max(np.dot(ab, ab), 1e-18), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + t * ab)))


def distance_to_footprint(point: np.ndarray, box: Box) -> float:
    """Distance (m) from a ground point ``[2]`` to a box's footprint; 0 inside it."""
    hull = _hull(box)
    if _overlap(hull, point[None, :]):
        return 0.0
    return min(
        _point_segment_distance(point, hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull))
    )


def footprint_gap(first: Box, second: Box) -> float:
    """Smallest distance (m) between two boxes' footprints; 0 when they touch or overlap.

    For convex polygons that do not overlap, the distance is reached between a vertex of
    one and an edge of the other.
    """
    hull_a, hull_b = _hull(first), _hull(second)
    if _overlap(hull_a, hull_b):
        return 0.0
    best = np.inf
    for points, polygon in ((hull_a, hull_b), (hull_b, hull_a)):
        for point in points:
            for index in range(len(polygon)):
                a, b = polygon[index], polygon[(index + 1) % len(polygon)]
                best = min(best, _point_segment_distance(point, a, b))
    return float(best)


def _overlap(hull_a: np.ndarray, hull_b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (touching counts as overlapping)."""
    for polygon in (hull_a, hull_b):
        for index in range(len(polygon)):
            edge = polygon[(index + 1) % len(polygon)] - polygon[index]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = hull_a @ axis, hull_b @ axis
            if pa.max() < pb.min() - 1e-9 or pb.max() < pa.min() - 1e-9:
                return False
    return True


def summarize_course(course: Course) -> CourseSummary:
    """The course's key dimensions."""
    xmin, xmax, ymin, ymax = course.bounds
    walls = [box for box in course.boxes if box.kind == "wall"]
    gaps = [footprint_gap(a, b) for a, b in itertools.combinations(walls, 2)]
    gaps = [gap for gap in gaps if gap > 1e-6]
    clearances = []
    for ceiling in (box for box in course.boxes if box.kind == "ceiling"):
        x, y = ceiling.center[0], ceiling.center[1]
        extent = ceiling.vertical_extent(x, y)
        if extent is None:
            continue
        ground = 0.0
        for box in course.boxes:
            if box.kind in ("ramp", "floor"):
                under = box.vertical_extent(x, y)
                if under is not None:
                    ground = max(ground, under[1])
        clearances.append(extent[0] - ground)
    slopes = []
    for ramp in (box for box in course.boxes if box.kind == "ramp"):
        normal = ramp.rotation()[:, 2]
        slopes.append(float(np.degrees(np.arccos(min(1.0, abs(normal[2]))))))
    start, goal = course.start, course.goal
    return CourseSummary(
        name=course.name,
        description=course.description,
        time_limit=course.time_limit,
        area=(xmax - xmin, ymax - ymin),
        straight_distance=float(np.hypot(goal.x - start.x, goal.y - start.y)),
        smallest_wall_gap=min(gaps) if gaps else None,
        lowest_clearance=min(clearances) if clearances else None,
        steepest_slope=max(slopes) if slopes else None,
        terrain=None if course.terrain is None else _terrain_words(course),
    )


def _terrain_words(course: Course) -> str:
    spec, field = course.terrain, course.heightfield()
    parts = []
    if spec.image is not None:
        parts.append(
            f"image {Path(spec.image).name} ({spec.size[0]:g} x {spec.size[1]:g} m, white "
            f"{100 * spec.height_scale:.0f} cm)"
        )
    if spec.amplitude > 0 or spec.image is None:
        parts.append(f"{100 * spec.amplitude:.0f} cm bumps about {spec.feature_size:.2f} m wide")
    return (
        f"{', '.join(parts)}, slope "
        f"{spec.slope:g} degrees, heights {field.heights.min():.3f} to "
        f"{field.heights.max():.3f} m ({field.shape[0]} x {field.shape[1]} samples, "
        f"{spec.resolution:g} m apart)"
    )
