"""The obstacle-aware wavefront cost map (the paper's Algorithm 2).

A grid over the course bounds; cells whose centre lies within the robot's footprint
radius of a wall (or of a ceiling, for planners that cannot deform) are blocked; Dijkstra
from the goal's cell over the 8-connected grid of free cells (any two free neighbours are
joined, diagonals included, no corner-cutting rule), each step costing the distance
between cell centres. ``values[iy, ix]`` is then metres to the goal (``inf`` where
blocked or unreachable).

With ``clearance_penalty`` > 0 each step costs ``length * (1 + clearance_penalty *
exp(-d / CLEARANCE_SCALE))``, ``d`` the distance from the step's end to the nearest
blocked cell: paths keep away from walls and the values are no longer pure metres.

On a course with terrain, the slope under the robot (the heights smoothed over its
footprint) weighs each step by how much slower the robot climbs it
(``terrain_step_weight``): steep ground costs up to ``CLIMB_WEIGHT_MAX`` times level
ground, never blocks (a blocked band across a hill would leave no finite value at the
start, and MPPI nothing to descend). A step up that the robot cannot climb (a rise of
more than ``ground_steps.STEP_CLIMB_LIMIT`` within ``ground_steps.STEP_RUN``) closes the
moves that climb it, head-on or slanting, not the way down or along it (``closed_moves``):
the wavefront leads around it.

Hills steeper than the robot climbs head-on are climbed slanting
(``CostMap.switchback_direction``, for the hybrid's turn decisions): measured, the roll
primitives slide back on 6-7 degrees straight up from half their faces but gain from every
face with the heading 15-60 degrees off the fall line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tensegrity_mpc.control.ground_steps import (
    may_have_steps,
    unclimbable_moves,
)
from tensegrity_mpc.control.settings import FOOTPRINT_RADIUS, MPPISettings
from tensegrity_mpc.courses import Box, Course
from tensegrity_mpc.errors import UserError

if TYPE_CHECKING:
    # torch is only needed by ``lookup`` (the MPPI cost); planners that use the grid alone
    # (A*) must not pay for loading it.
    import torch

__all__ = ["FOOTPRINT_RADIUS", "CostMap", "wavefront"]

CLEARANCE_SCALE = 0.1  # m
#: Gaussian smoothing (m) of the values before their descent direction is taken: the
#: 8-connected wavefront's raw gradient turns in 45-degree steps from cell to cell.
DESCENT_SMOOTHING = 0.1
#: The largest grid built: 2,000,000 cells (28 m x 28 m at 2 cm) peaked at about 0.7 GB
#: while building (measured); a larger one is refused with its size rather than risk
#: exhausting memory (bounds of +-1000 m at 2 cm would need 10^10 cells).
MAX_CELLS = 2_000_000
NEIGHBOURS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]
#: The slope (degrees) at which the roll primitives stop gaining ground: measured with
#: ``benchmarks/climbable_slope.py`` (best of roll_forward and roll_backward, six faces,
#: 3 rolls): median 0.179, 0.140, 0.104, 0.087 and 0.025 m per roll at 0, 2, 4, 5 and 8
#: degrees, no face gaining 5 cm at 9 degrees or more; a line through the progress
#: reaches zero at about 9.4 degrees.
CLIMB_LIMIT = 9.4
#: The most a step on steep ground costs, in level-ground steps (reached 0.5 degrees short
#: of ``CLIMB_LIMIT``).
CLIMB_WEIGHT_MAX = 20.0
#: Slope (degrees) of the fall line above which the hybrid climbs slanting: every face
#: climbs 5 degrees head-on, only half of them 6 (``benchmarks/climbable_slope.py``,
#: heading 0).
SWITCHBACK_GRADE = 5.0
#: The slant (rad) off the fall line of a switchback, and how far (rad) the
#: heading may stray from it before a turn: headings 15-45 degrees off the fall line of a
#: 6 or 7 degree hill gain 4-6 cm of height per roll from every face (the same benchmark
#: with ``--headings``), straight up loses 5-7 cm.
SWITCHBACK_ANGLE = math.radians(30.0)
SWITCHBACK_TOLERANCE = math.radians(15.0)
#: A switchback turns to its other side before its path comes within this of the course
#: bounds (m): the robot is 0.33 m across, and leaving the bounds ends an episode.
SWITCHBACK_MARGIN = 0.4
SWITCHBACK_LOOKAHEAD = 0.3  # m along the slant that must stay inside the margin
#: Smoothing (m) of the terrain's gradient whose direction is a switchback's fall line:
#: about the robot's size, so that single bumps do not swing it.
SWITCHBACK_SMOOTHING = 0.3
#: Slope (degrees) of the fall line above which the hybrid's ``hill_rolling`` hands the
#: climb to the roll primitive: on a hill MPPI over the GNN does not see which rolls gain
#: (rough_terrain README: rank correlation 0.16 on rough_hill), and the hill gaits climb
#: 5 degrees at 9.6 cm per roll. 3 degrees: above the median slope of ``rough`` (1.8),
#: where the hybrid already reaches the goal 10 of 10, below that of ``rough_hill`` (7.1).
HILL_ROLL_GRADE = 3.0
#: ``CostMap.climbing_mask``: the descent climbs a slope where it lies within 60 degrees
#: of the uphill fall line (its cosine above this), as ``CostMap.leads_up_a_hill`` reads it.
CLIMB_ALIGNMENT = 0.5


def climbs_hill(course: Course) -> bool:
    """Does the way from ``course``'s start to its goal climb its terrain by more than
    ``HILL_ROLL_GRADE`` on average: the goal's ground higher than the start's by more than
    ``tan(HILL_ROLL_GRADE)`` times their distance? (Procedural slopes and image heights
    alike; ramps are boxes and do not count, and neither does a course that runs downhill.)
    ``rough_hill`` climbs 7 degrees, ``rough``'s bumps less than one."""
    if course.terrain is None:
        return False
    start, goal = course.start, course.goal
    # One call: each builds the course's heightfield.
    goal_height, start_height = course.ground_height(
        np.array([goal.x, start.x]), np.array([goal.y, start.y])
    )
    rise = float(goal_height - start_height)
    run = math.hypot(goal.x - start.x, goal.y - start.y)
    return rise > math.tan(math.radians(HILL_ROLL_GRADE)) * run


def terrain_step_weight(slope_degrees: np.ndarray) -> np.ndarray:
    """How many times longer a metre takes on ``slope_degrees`` than on level ground, from
    the measured progress per roll falling linearly to zero at ``CLIMB_LIMIT``, at most
    ``CLIMB_WEIGHT_MAX``. Uphill and downhill alike: the wavefront has no direction."""
    slope = np.abs(np.asarray(slope_degrees, dtype=float))
    return np.minimum(1.0 / np.maximum(1.0 - slope / CLIMB_LIMIT, 1e-9), CLIMB_WEIGHT_MAX)


def terrain_gradient(
    course: Course, xs: np.ndarray, ys: np.ndarray, footprint: float
) -> np.ndarray:
    """Gradient ``[ny, nx, 2]`` (dh/dx, dh/dy) of the course's terrain at the cells ``xs``,
    ``ys`` (m), the heights first smoothed by a Gaussian of ``footprint / 2`` m: the robot
    spans its footprint and does not feel a bump smaller than itself as a slope."""
    from scipy.ndimage import gaussian_filter

    grid_x, grid_y = np.meshgrid(xs, ys)
    heights = course.ground_height(grid_x, grid_y)
    spacing = float(xs[1] - xs[0]) if len(xs) > 1 else 1.0
    smooth = gaussian_filter(heights, sigma=max(footprint / 2.0 / spacing, 1e-9), mode="nearest")
    dh_dy, dh_dx = np.gradient(smooth, spacing)
    return np.stack([dh_dx, dh_dy], axis=-1)


def terrain_slopes(course: Course, xs: np.ndarray, ys: np.ndarray, footprint: float) -> np.ndarray:
    """Slope (degrees) ``[ny, nx]`` of the course's terrain at the cells ``xs``, ``ys``
    (m), smoothed as ``terrain_gradient``."""
    return gradient_slope(terrain_gradient(course, xs, ys, footprint))


def gradient_slope(gradient: np.ndarray) -> np.ndarray:
    """Slope (degrees) ``[...]`` of the ground from its gradient ``[..., 2]``."""
    return np.degrees(np.arctan(np.hypot(gradient[..., 0], gradient[..., 1])))


def _rotated(vector: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


@dataclass
class CostMap:
    values: np.ndarray  # [ny, nx] m to the goal, inf where blocked or unreachable
    origin: tuple[float, float]  # (x, y) of the centre of cell [0, 0] (m)
    resolution: float  # m per cell
    blocked: np.ndarray  # [ny, nx] bool
    #: [ny, nx, 2] smoothed terrain gradient (dh/dx, dh/dy), None on level ground
    ground_gradient: np.ndarray | None = None
    #: [8, ny, nx] bool: the robot's move from a cell to its neighbour ``NEIGHBOURS[k]``
    #: climbs a step it cannot (``ground_steps``); None where the ground has no such step
    closed_moves: np.ndarray | None = None
    _tables: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_course(
        cls,
        course: Course,
        resolution: float,
        clearance_penalty: float = 0.0,
        block_ceilings: bool = False,
        footprint_radius: float = FOOTPRINT_RADIUS,
        bounds_as_walls: bool = False,
    ) -> CostMap:
        """The wavefront of ``course``. Ceilings block only when ``block_ceilings``; the
        course bounds only when ``bounds_as_walls`` (cells within ``footprint_radius`` of
        them, as a wall's footprint is inflated; with a clearance penalty the cells
        beside them then cost more too)."""
        if resolution <= 0:
            raise ValueError("resolution must be > 0")
        xmin, xmax, ymin, ymax = course.bounds
        nx = math.floor((xmax - xmin) / resolution) + 1
        ny = math.floor((ymax - ymin) / resolution) + 1
        if nx * ny > MAX_CELLS:
            raise UserError(
                f"course {course.name}: its cost map would have {nx * ny:,} cells ({nx} x {ny} "
                f"at {resolution:g} m), more than the {MAX_CELLS:,} allowed (about 0.7 GB); "
                "shrink the bounds"
            )
        xs = xmin + resolution * np.arange(nx)
        ys = ymin + resolution * np.arange(ny)
        grid_x, grid_y = np.meshgrid(xs, ys)
        points = np.stack([grid_x.ravel(), grid_y.ravel()], axis=1)
        blocking = [
            box
            for box in course.boxes
            if box.kind == "wall" or (box.kind == "ceiling" and block_ceilings)
        ]
        blocked = within_footprints(points, blocking, footprint_radius).reshape(ny, nx)
        if bounds_as_walls:
            # Leaving the bounds ends an episode, as a wall would stop the robot; without
            # this the descent runs along the edge of the course wherever the goal lies
            # ahead (rough_hill: out at the side 1.5-2.2 m up the hill, 7 of 10 episodes).
            blocked |= (
                (grid_x < xmin + footprint_radius)
                | (grid_x > xmax - footprint_radius)
                | (grid_y < ymin + footprint_radius)
                | (grid_y > ymax - footprint_radius)
            )
        climb_weight, gradient, closed_moves = np.ones((ny, nx)), None, None
        if course.terrain is not None:
            gradient = terrain_gradient(course, xs, ys, max(footprint_radius, resolution))
            climb_weight = terrain_step_weight(gradient_slope(gradient))
            if may_have_steps(course):
                closed_moves = unclimbable_moves(course, xs, ys, NEIGHBOURS)
        cost_map = cls(
            np.full((ny, nx), np.inf),
            (float(xmin), float(ymin)),
            resolution,
            blocked,
            gradient,
            closed_moves,
        )
        goal = cost_map.cell_of(course.goal.x, course.goal.y)
        if blocked[goal]:
            raise UserError(f"course {course.name}: the goal is blocked on the cost map")
        step_weight = np.ones((ny, nx))
        if clearance_penalty > 0:
            from scipy.ndimage import distance_transform_edt

            clearance = distance_transform_edt(~blocked) * resolution
            step_weight = 1.0 + clearance_penalty * np.exp(-clearance / CLEARANCE_SCALE)
        cost_map.values = wavefront(
            blocked, goal, resolution, step_weight * climb_weight, closed_moves
        )
        return cost_map

    @classmethod
    def from_settings(cls, course: Course, settings: MPPISettings) -> CostMap:
        """The MPPI's wavefront of ``course``: the settings' resolution, clearance penalty,
        footprint radius and bounds as walls (ceilings do not block: MPPI may squeeze
        under them)."""
        return cls.from_course(
            course,
            settings.cost_map_resolution,
            settings.clearance_penalty,
            footprint_radius=settings.footprint_radius,
            bounds_as_walls=settings.bounds_as_walls,
        )

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """``(iy, ix)`` of the cell whose centre is nearest to (x, y), clipped to the grid."""
        iy, ix = self.cells_of(np.array([x, y], dtype=float))
        return int(iy), int(ix)

    def cells_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``cell_of`` for plane points ``[..., 2]`` (m): index arrays ``iy``, ``ix`` ``[...]``."""
        ny, nx = self.values.shape
        cells = np.rint((np.asarray(points, dtype=float) - self.origin) / self.resolution)
        ix = np.clip(cells[..., 0], 0, nx - 1).astype(int)
        iy = np.clip(cells[..., 1], 0, ny - 1).astype(int)
        return iy, ix

    def value_at(self, x: float, y: float) -> float:
        return float(self.values[self.cell_of(x, y)])

    def lookup(
        self,
        xy: torch.Tensor,
        blocked_offset: float | None = None,
        blocked_slope: float = 0.0,
    ) -> torch.Tensor:
        """Bilinear interpolation of the values at points ``[..., 2]`` (m) -> ``[...]``.

        Outside the grid the nearest edge cell is used. A blocked or unreachable corner
        makes the result ``inf``, unless ``blocked_offset`` is given: then such a cell
        costs the value of the nearest finite cell, plus ``blocked_offset`` (m), plus
        ``blocked_slope`` times the distance to that cell (m per m). A large, finite cost
        for sampling controllers that still slopes down out of an obstacle's inflated
        footprint: with one flat value there, a robot whose CoM is inside (it can be,
        the footprint is a bound) sees every plan cost the same and stalls.
        """
        import torch

        # Built once per fill rule, dtype and device: lookup runs in every MPPI cost.
        # (So ``values`` must not be changed after the first lookup.)
        key = (blocked_offset, blocked_slope, xy.dtype, xy.device)
        if key not in self._tables:
            values = self.values
            if blocked_offset is not None:
                values = self.filled_values(blocked_offset, blocked_slope)
            self._tables[key] = torch.as_tensor(values, dtype=xy.dtype, device=xy.device)
        table = self._tables[key]
        ny, nx = self.values.shape
        fx = ((xy[..., 0] - self.origin[0]) / self.resolution).clamp(0, nx - 1)
        fy = ((xy[..., 1] - self.origin[1]) / self.resolution).clamp(0, ny - 1)
        x0 = fx.floor().long().clamp(max=nx - 2) if nx > 1 else fx.floor().long()
        y0 = fy.floor().long().clamp(max=ny - 2) if ny > 1 else fy.floor().long()
        x1, y1 = (x0 + 1).clamp(max=nx - 1), (y0 + 1).clamp(max=ny - 1)
        wx, wy = fx - x0, fy - y0
        v00, v01 = table[y0, x0], table[y0, x1]
        v10, v11 = table[y1, x0], table[y1, x1]
        top = v00 * (1 - wx) + v01 * wx
        bottom = v10 * (1 - wx) + v11 * wx
        result = top * (1 - wy) + bottom * wy
        corners_finite = (
            torch.isfinite(v00) & torch.isfinite(v01) & torch.isfinite(v10) & torch.isfinite(v11)
        )
        return torch.where(corners_finite, result, torch.full_like(result, math.inf))

    def filled_values(self, offset: float, slope: float) -> np.ndarray:
        """``values`` with every blocked or unreachable cell set to the value of its
        nearest finite cell + ``offset`` + ``slope`` * the distance to that cell (m)."""
        from scipy.ndimage import distance_transform_edt

        finite = np.isfinite(self.values)
        if not finite.any():
            return np.full(self.values.shape, offset)
        distance, (iy, ix) = distance_transform_edt(~finite, return_indices=True)
        nearest = self.values[iy, ix]
        return np.where(finite, self.values, nearest + offset + slope * distance * self.resolution)

    def descent_field(self, smoothing: float = DESCENT_SMOOTHING) -> np.ndarray:
        """Unit descent directions ``[ny, nx, 2]`` of the values smoothed over ``smoothing``
        m (a Gaussian over free cells only, so walls do not bend it); a blocked cell takes
        its nearest free cell's direction; zero where the values are flat (the goal)."""
        from scipy.ndimage import distance_transform_edt, gaussian_filter

        finite = np.isfinite(self.values)
        if not finite.any():
            return np.zeros((*self.values.shape, 2))
        sigma = max(smoothing / self.resolution, 1e-6)
        weight = gaussian_filter(finite.astype(float), sigma)
        total = gaussian_filter(np.where(finite, self.values, 0.0), sigma)
        smoothed = total / np.maximum(weight, 1e-12)
        # Blocked cells take the nearest free cell's smoothed value before the gradient, so
        # that free cells beside a wall see no cliff.
        _, (iy, ix) = distance_transform_edt(~finite, return_indices=True)
        smoothed = smoothed[iy, ix]
        gradient_y, gradient_x = np.gradient(smoothed, self.resolution)
        descent = -np.stack([gradient_x, gradient_y], axis=-1)
        length = np.linalg.norm(descent, axis=-1, keepdims=True)
        descent = np.where(length > 1e-6, descent / np.maximum(length, 1e-12), 0.0)
        return descent[iy, ix]

    def descent_lookup(self, xy: torch.Tensor) -> torch.Tensor:
        """``descent_field()`` at the nearest cell to points ``[..., 2]`` (m) -> ``[..., 2]``."""
        import torch

        key = ("descent", xy.dtype, xy.device)
        if key not in self._tables:
            self._tables[key] = torch.as_tensor(
                self.descent_field(), dtype=xy.dtype, device=xy.device
            )
        return self.nearest_cell(self._tables[key], xy)

    def footprint_mask(self, boxes: Sequence[Box], radius: float) -> np.ndarray:
        """``[ny, nx]`` bool: the cells whose centres lie within ``radius`` (m) of any of
        ``boxes``' footprints (a negative ``radius``: at least ``-radius`` inside one)."""
        return within_footprints(self._cell_centres(), boxes, radius).reshape(self.shape)

    def _cell_centres(self) -> np.ndarray:
        """The plane positions (m) of every cell's centre, row by row ``[ny * nx, 2]``."""
        ny, nx = self.values.shape
        grid_x, grid_y = np.meshgrid(
            self.origin[0] + self.resolution * np.arange(nx),
            self.origin[1] + self.resolution * np.arange(ny),
        )
        return np.stack([grid_x.ravel(), grid_y.ravel()], axis=1)

    def sloping_mask(self, course: Course, grade: float, margin: float = 0.0) -> np.ndarray:
        """``[ny, nx]`` bool: the cells whose ground slopes more than ``grade`` (degrees)
        and stays that steep for ``margin`` (m) around: at least ``margin`` inside the
        footprint of a ramp or floor whose top face tilts more than that, or where the
        terrain's gradient (smoothed over the footprint, as the wavefront's climb weight
        reads it) is steeper, less ``margin`` from the edge of such ground."""
        sloping = self.footprint_mask(tilted_ground(course, math.radians(grade)), -margin)
        if self.ground_gradient is not None:
            from scipy.ndimage import binary_erosion

            steep = gradient_slope(self.ground_gradient) > grade
            cells = round(margin / self.resolution)
            if cells > 0:
                disk = np.hypot(*np.mgrid[-cells : cells + 1, -cells : cells + 1]) <= cells
                steep = binary_erosion(steep, disk, border_value=1)
            sloping |= steep
        return sloping

    def ground_slope_field(self, course: Course) -> np.ndarray:
        """The ground's gradient (dh/dx, dh/dy, pointing uphill) ``[ny, nx, 2]``: within
        the footprint of a tilted ramp or floor, its top face's; elsewhere the terrain's
        (smoothed, ``ground_gradient``), or 0 on level ground."""
        if self.ground_gradient is not None:
            gradient = np.array(self.ground_gradient, dtype=float)
        else:
            gradient = np.zeros((*self.shape, 2))
        for box in tilted_ground(course, 0.0):
            normal = top_face_normal(box)
            # The plane n . p = c has dh/dx = -n_x / n_z, dh/dy = -n_y / n_z.
            gradient[self.footprint_mask([box], 0.0)] = -normal[:2] / normal[2]
        return gradient

    def climbing_mask(self, course: Course, grade: float) -> np.ndarray:
        """``[ny, nx]`` bool: the cells of ``sloping_mask(course, grade)`` where the
        descent (``descent_field``, the way the wavefront leads) climbs the slope: within
        60 degrees of its uphill fall line (``CLIMB_ALIGNMENT``). Down a slope, or across
        it, False."""
        sloping = self.sloping_mask(course, grade)
        gradient = self.ground_slope_field(course)
        length = np.linalg.norm(gradient, axis=-1)
        along = (self.descent_field() * gradient).sum(axis=-1)
        return sloping & (along > CLIMB_ALIGNMENT * np.maximum(length, 1e-12))

    def beyond_climbs_mask(
        self, course: Course, grade: float, distance: float, climbing: np.ndarray | None = None
    ) -> np.ndarray:
        """``[ny, nx]`` bool: the level ground past the top of a climb: the free cells
        outside ``sloping_mask(course, grade)`` within ``distance`` (m) of a cell of
        ``climbing_mask(course, grade)`` that the climb leads up onto and the wavefront
        leads onto from it: on that cell's uphill side (within 90 degrees of its uphill
        direction), and lower on the cost map by at least ``CLIMB_ALIGNMENT`` x their
        distance (the descent within 60 degrees of the way there). At a slope's foot the
        cells are higher, beside it about as high, and below a slope's foot (where a
        descent leads back up the slope) on its downhill side: none is included.
        ``climbing``: ``climbing_mask(course, grade)`` where the caller has it already (it
        smooths the whole map for the descent field)."""
        beyond = np.zeros(self.shape, dtype=bool)
        cells = round(distance / self.resolution)
        if climbing is None:
            climbing = self.climbing_mask(course, grade)
        if cells <= 0 or not climbing.any():
            return beyond
        ny, nx = self.shape
        finite = np.isfinite(self.values)
        values = np.where(finite, self.values, np.inf)
        climb_values = np.where(climbing & finite, self.values, -np.inf)
        uphill = self.ground_slope_field(course)
        uphill = uphill / np.maximum(np.linalg.norm(uphill, axis=-1, keepdims=True), 1e-12)
        # Every offset of the disk once: O(cells^2) whole-grid comparisons, once per course.
        for dy in range(-cells, cells + 1):
            for dx in range(-cells, cells + 1):
                offset = math.hypot(dx, dy)
                if offset > cells or offset == 0:
                    continue
                drop = CLIMB_ALIGNMENT * offset * self.resolution
                # target[y, x] against source[y - dy, x - dx], on the overlap of the two.
                target = (slice(max(dy, 0), ny + min(dy, 0)), slice(max(dx, 0), nx + min(dx, 0)))
                source = (slice(max(-dy, 0), ny - max(dy, 0)), slice(max(-dx, 0), nx - max(dx, 0)))
                up_onto = (uphill[source] @ np.array([dx, dy])) > 0.0
                beyond[target] |= up_onto & (values[target] <= climb_values[source] - drop)
        return beyond & finite & ~self.sloping_mask(course, grade)

    def nearest_cell(self, table: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """``table`` ``[ny, nx, ...]`` (a field on this map's grid) at the nearest cell to
        points ``[..., 2]`` (m) -> ``[..., ...]``."""
        ny, nx = self.values.shape
        ix = ((xy[..., 0] - self.origin[0]) / self.resolution).round().clamp(0, nx - 1).long()
        iy = ((xy[..., 1] - self.origin[1]) / self.resolution).round().clamp(0, ny - 1).long()
        return table[iy, ix]

    def route(self, x: float, y: float) -> np.ndarray:
        """The wavefront's path from the cell of (x, y) to the goal: the centres ``[N, 2]``
        (m) of the cells met going each time to the cheapest of the 8 neighbours, until no
        neighbour is cheaper (the goal's cell; Dijkstra's values have no other minimum).
        Empty ``[0, 2]`` where (x, y)'s cell is blocked or cannot reach the goal."""
        ny, nx = self.values.shape
        iy, ix = self.cell_of(x, y)
        if not np.isfinite(self.values[iy, ix]):
            return np.zeros((0, 2))
        cells = [(iy, ix)]
        # Each step strictly lowers the value, so the walk ends within the grid's size.
        for _ in range(ny * nx):
            best = min(
                (
                    (self.values[iy + dy, ix + dx], iy + dy, ix + dx)
                    for dy, dx in NEIGHBOURS
                    if 0 <= iy + dy < ny and 0 <= ix + dx < nx
                ),
                key=lambda entry: entry[0],
            )
            if not best[0] < self.values[iy, ix]:
                break
            iy, ix = best[1], best[2]
            cells.append((iy, ix))
        indices = np.array(cells, dtype=float)
        return np.asarray(self.origin) + self.resolution * indices[:, ::-1]

    def descent_direction(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Unit vector from ``xy`` to the cheapest cell within the square of half-side
        ``radius`` around it (Algorithm 1, lines 4-8); zero if that cell is ``xy``'s own."""
        ny, nx = self.values.shape
        iy, ix = self.cell_of(float(xy[0]), float(xy[1]))
        span = max(1, round(radius / self.resolution))
        y0, y1 = max(0, iy - span), min(ny, iy + span + 1)
        x0, x1 = max(0, ix - span), min(nx, ix + span + 1)
        window = self.values[y0:y1, x0:x1]
        if not np.isfinite(window).any():
            return np.zeros(2)
        flat = int(np.argmin(np.where(np.isfinite(window), window, np.inf)))
        wy, wx = divmod(flat, window.shape[1])
        target = np.array(
            [
                self.origin[0] + (x0 + wx) * self.resolution,
                self.origin[1] + (y0 + wy) * self.resolution,
            ]
        )
        offset = target - np.asarray(xy, dtype=float)[:2]
        length = float(np.linalg.norm(offset))
        return offset / length if length > 1e-12 else np.zeros(2)

    def leads_up_a_hill(self, xy: np.ndarray, descent: np.ndarray, grade: float) -> bool:
        """Whether ``descent`` (unit ``[2]``) at ``xy`` (m) leads up ground steeper than
        ``grade`` (degrees; the terrain's gradient smoothed over ``SWITCHBACK_SMOOTHING``),
        within 60 degrees of the fall line. False without terrain."""
        if self.ground_gradient is None:
            return False
        uphill = self._smoothed_gradient()[self.cell_of(float(xy[0]), float(xy[1]))]
        if float(gradient_slope(uphill)) <= grade:
            return False
        return float(descent @ uphill) >= 0.5 * float(np.linalg.norm(uphill))

    def switchback_direction(
        self, xy: np.ndarray, descent: np.ndarray, heading: np.ndarray
    ) -> tuple[np.ndarray, float | None]:
        """Where to roll on a hill, and how far (rad) the heading may stray from it
        (``None``: the caller's own tolerance).

        Where ``descent`` (unit, from ``descent_direction``) leads up a hill (within 60
        degrees of the fall line, the terrain's gradient smoothed over
        ``SWITCHBACK_SMOOTHING``) steeper than ``SWITCHBACK_GRADE``, the direction slants
        ``SWITCHBACK_ANGLE`` to one side of the fall line (elsewhere ``descent``):
        the side nearer the rolling axis ``heading`` (unit; the robot rolls either way), so a
        leg continues, unless that slant would bring the robot within
        ``SWITCHBACK_MARGIN`` of the bounds or onto a blocked cell within
        ``SWITCHBACK_LOOKAHEAD``: then the other side (the switchback's turn).
        """
        # Only where the wavefront leads up the hill (within 60 degrees of the fall line)
        # and the hill is steeper than the robot climbs head-on.
        if not self.leads_up_a_hill(xy, descent, SWITCHBACK_GRADE):
            return descent, None
        uphill = self._smoothed_gradient()[self.cell_of(float(xy[0]), float(xy[1]))]
        fall_line = uphill / float(np.linalg.norm(uphill))
        sides = [_rotated(fall_line, SWITCHBACK_ANGLE), _rotated(fall_line, -SWITCHBACK_ANGLE)]
        sides.sort(key=lambda side: -abs(float(side @ heading)))
        for side in sides:
            if self._room_along(np.asarray(xy, dtype=float)[:2], side):
                return side, SWITCHBACK_TOLERANCE
        return descent, None

    def _smoothed_gradient(self) -> np.ndarray:
        """``ground_gradient`` smoothed over ``SWITCHBACK_SMOOTHING`` m ``[ny, nx, 2]``."""
        if "switchback" not in self._tables:
            from scipy.ndimage import gaussian_filter

            sigma = max(SWITCHBACK_SMOOTHING / self.resolution, 1e-6)
            self._tables["switchback"] = np.stack(
                [
                    gaussian_filter(self.ground_gradient[..., k], sigma, mode="nearest")
                    for k in range(2)
                ],
                axis=-1,
            )
        return self._tables["switchback"]

    def _room_along(self, xy: np.ndarray, direction: np.ndarray) -> bool:
        """Whether ``xy + SWITCHBACK_LOOKAHEAD * direction`` is free and at least
        ``SWITCHBACK_MARGIN`` inside the grid (the course bounds)."""
        ahead = xy + SWITCHBACK_LOOKAHEAD * direction
        ny, nx = self.values.shape
        low = np.array(self.origin) + SWITCHBACK_MARGIN
        high = np.array(self.origin) + self.resolution * np.array([nx - 1, ny - 1])
        high = high - SWITCHBACK_MARGIN
        inside = bool((ahead >= low).all() and (ahead <= high).all())
        return inside and np.isfinite(self.values[self.cell_of(float(ahead[0]), float(ahead[1]))])


def top_face_normal(box: Box) -> np.ndarray:
    """The unit normal ``[3]`` of the box's most nearly horizontal face pair, pointing up
    (the world frame): the normal of a ramp's top face."""
    rotation = box.rotation()
    column = int(np.argmax(np.abs(rotation[2])))
    return rotation[:, column] * np.sign(rotation[2, column])


def surface_tilt(box: Box) -> float:
    """The angle (rad) between vertical and the normal of the box's most nearly horizontal
    face pair: a ramp's slope, 0 for a level box."""
    return math.acos(min(1.0, float(top_face_normal(box)[2])))


def tilted_ground(course: Course, tilt: float) -> list[Box]:
    """The course's ramps and floors whose top face tilts more than ``tilt`` (rad)."""
    return [
        box for box in course.boxes if box.kind in ("ramp", "floor") and surface_tilt(box) > tilt
    ]


def within_footprints(points: np.ndarray, boxes: Sequence[Box], radius: float) -> np.ndarray:
    """Whether each ground point ``[N, 2]`` lies within ``radius`` of any of the boxes'
    footprints ``[N]`` (a negative ``radius``: at least ``-radius`` inside one; all False
    for no boxes)."""
    inside = np.zeros(len(points), dtype=bool)
    for box in boxes:
        inside |= inside_inflated_footprint(points, box, radius)
    return inside


def inside_inflated_footprint(points: np.ndarray, box, radius: float) -> np.ndarray:
    """Whether each ground point ``[N, 2]`` lies within ``radius`` of the box's footprint
    (the convex hull of its corners projected to the ground); a negative ``radius``: at
    least ``-radius`` inside it (the footprint shrunk, as a slope's edges are left out)."""
    from scipy.spatial import ConvexHull

    corners = box.footprint_corners()
    hull = corners[ConvexHull(corners).vertices]
    inside = np.ones(len(points), dtype=bool)
    distance = np.full(len(points), np.inf)
    for index in range(len(hull)):
        a, b = hull[index], hull[(index + 1) % len(hull)]
        edge = b - a
        # Counter-clockwise hull: a point is inside when left of every edge.
        cross = edge[0] * (points[:, 1] - a[1]) - edge[1] * (points[:, 0] - a[0])
        inside &= cross >= 0
        t = np.clip(((points - a) @ edge) / (edge @ edge), 0.0, 1.0)
        distance = np.minimum(distance, np.linalg.norm(points - (a + t[:, None] * edge), axis=1))
    if radius < 0:
        return inside & (distance >= -radius)
    return inside | (distance <= radius)


def wavefront(
    blocked: np.ndarray,
    goal: tuple[int, int],
    resolution: float,
    step_weight: np.ndarray,
    closed_moves: np.ndarray | None = None,
) -> np.ndarray:
    """Dijkstra from ``goal`` over free cells, 8-connected; ``[ny, nx]`` costs.

    A step from a cell to a free neighbour ``j`` costs the distance between their centres
    times ``step_weight[j]``; the graph is directed because of that weight.
    ``closed_moves[k, iy, ix]`` (``[8, ny, nx]`` bool), where given, closes the robot's
    move from cell (iy, ix) to its neighbour ``NEIGHBOURS[k]`` (a step up it cannot climb)
    while the move back stays open.
    """
    ny, nx = blocked.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    sources, targets, weights = [], [], []
    for dy, dx in NEIGHBOURS:
        # Every pair (cell, cell + (dy, dx)) inside the grid, both free.
        from_y = slice(max(0, -dy), ny - max(0, dy))
        from_x = slice(max(0, -dx), nx - max(0, dx))
        to_y = slice(max(0, dy), ny - max(0, -dy))
        to_x = slice(max(0, dx), nx - max(0, -dx))
        free = ~blocked[from_y, from_x] & ~blocked[to_y, to_x]
        if closed_moves is not None:
            # The search runs from the goal outwards: this edge is the robot's move from
            # cell + (dy, dx) back to cell, in direction (-dy, -dx).
            free &= ~closed_moves[NEIGHBOURS.index((-dy, -dx))][to_y, to_x]
        sources.append(index[from_y, from_x][free])
        targets.append(index[to_y, to_x][free])
        weights.append(resolution * math.hypot(dy, dx) * step_weight[to_y, to_x][free])
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))),
        shape=(ny * nx, ny * nx),
    ).tocsr()
    values = dijkstra(graph, directed=True, indices=int(index[goal]))
    return values.reshape(ny, nx)
