"""A* re-planning over motion primitives (the paper's baseline, ref. ``our_ral``).

The search runs over planar poses (x, y, theta); the successors of a pose are the
primitives' mean SE(2) deltas (dx along the heading, dy to its left, dtheta), measured
beforehand with a dynamics model (``primitives.effects``; the paper uses the GNN). The
cost of a step is the primitive's mean duration (s), so plans are fast, not short. Poses
whose footprint (a rectangle of the robot's resting depth and width) overlaps a wall or a
ceiling are refused: A* cannot plan to deform, so ceilings block it. Closed set: cells of
``position_resolution`` x ``heading_resolution``. After ``max_expansions`` expanded poses
(the planning timeout, counted in search steps so that the same seed gives the same
episode on any machine and under any load; 12,000 take 1.5 s on one idle core of the
2-core development machine, 2.7 s with three processes sharing it) the best partial
plan (the expanded pose with the lowest heuristic) is returned. ``timeout`` (s of wall
clock) is only a guard against a slow machine and should not bind.

Heuristics (in seconds):

- ``wavefront``: the grid wavefront distance to the goal divided by the fastest roll's
  speed;
- ``reverse``: a Dijkstra from the goal over the (x, y, theta) grid with the primitives
  reversed, so it knows the robot can only roll along its heading and must turn first.

The controller executes the first primitive of a plan, then re-plans from the observed
pose.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.control.base import BaseController
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import Decision, Observation
from tensegrity_mpc.primitives import PrimitiveRunner
from tensegrity_mpc.primitives.effect_table import EffectStatistics
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

# The robot's resting size, rounded (``tensegrity-mpc robot`` prints it: 0.222 m along the
# heading, 0.325 m along the axis, from ``sim.rest_poses.resting_dimensions``; a test
# checks these against it). Not computed here: that needs MuJoCo, which the planners never
# load, and the exact values would change every A* result measured so far.
FOOTPRINT_DEPTH = 0.22  # m along the heading
FOOTPRINT_WIDTH = 0.325  # m along the principal axis


@dataclass(frozen=True)
class PrimitiveDelta:
    name: str
    dx: float  # m, along the heading
    dy: float  # m, to the left
    dtheta: float  # rad
    duration: float  # s

    def apply(self, pose: tuple[float, float, float]) -> tuple[float, float, float]:
        x, y, theta = pose
        c, s = math.cos(theta), math.sin(theta)
        return (
            x + c * self.dx - s * self.dy,
            y + s * self.dx + c * self.dy,
            float(geometry.wrap_angle(theta + self.dtheta)),
        )

    def reverse(self, pose: tuple[float, float, float]) -> tuple[float, float, float]:
        """The pose from which this primitive leads to ``pose``."""
        x, y, theta = pose
        previous = theta - self.dtheta
        c, s = math.cos(previous), math.sin(previous)
        return (
            x - (c * self.dx - s * self.dy),
            y - (s * self.dx + c * self.dy),
            float(geometry.wrap_angle(previous)),
        )


def deltas_from_effects(
    table: list[EffectStatistics], condition: str = "flat"
) -> list[PrimitiveDelta]:
    """The mean deltas of every primitive under ``condition`` from an effects table."""
    rows = [row for row in table if row.condition == condition]
    if not rows:
        raise ValueError(f"the effects table has no rows for condition {condition!r}")
    return [PrimitiveDelta(row.primitive, *row.mean, duration=row.duration_mean) for row in rows]


class FootprintChecker:
    """Whether the robot's footprint at a pose overlaps a wall or ceiling (or leaves the bounds)."""

    def __init__(self, course: Course, resolution: float = 0.02) -> None:
        self.course = course
        self.grid = CostMap.from_course(
            course, resolution, block_ceilings=True, footprint_radius=0.0
        )
        # Sample points of the footprint rectangle in the robot frame (x along the heading).
        xs = np.linspace(-FOOTPRINT_DEPTH / 2, FOOTPRINT_DEPTH / 2, 5)
        ys = np.linspace(-FOOTPRINT_WIDTH / 2, FOOTPRINT_WIDTH / 2, 7)
        self.samples = np.array([(x, y) for x in xs for y in ys])

    def free(self, pose: tuple[float, float, float]) -> bool:
        return bool(self.free_many(np.asarray(pose, dtype=float)[None])[0])

    def free_many(self, poses: np.ndarray) -> np.ndarray:
        """``[N, 3]`` poses -> ``[N]`` bool, vectorised."""
        x, y, theta = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
        c, s = np.cos(theta), np.sin(theta)
        px = x + c * self.samples[:, 0] - s * self.samples[:, 1]  # [N, S]
        py = y + s * self.samples[:, 0] + c * self.samples[:, 1]
        grid = self.grid
        ny, nx = grid.blocked.shape
        ix = np.clip(np.rint((px - grid.origin[0]) / grid.resolution).astype(int), 0, nx - 1)
        iy = np.clip(np.rint((py - grid.origin[1]) / grid.resolution).astype(int), 0, ny - 1)
        xmin, xmax, ymin, ymax = self.course.bounds
        inside = (x[:, 0] >= xmin) & (x[:, 0] <= xmax) & (y[:, 0] >= ymin) & (y[:, 0] <= ymax)
        return inside & ~grid.blocked[iy, ix].any(axis=1)


class ReverseWavefront:
    """Cost-to-go (s) over an (x, y, theta) grid by Dijkstra from the goal over reversed
    primitives; poses whose footprint collides are not entered."""

    def __init__(
        self,
        course: Course,
        deltas: list[PrimitiveDelta],
        checker: FootprintChecker,
        position_resolution: float = 0.1,
        heading_bins: int = 36,
    ) -> None:
        xmin, xmax, ymin, ymax = course.bounds
        self.origin = (xmin, ymin)
        self.resolution, self.bins = position_resolution, heading_bins
        self.shape = (
            int((ymax - ymin) / position_resolution) + 1,
            int((xmax - xmin) / position_resolution) + 1,
            heading_bins,
        )
        self.values = np.full(self.shape, np.inf)
        iy, ix, k = np.meshgrid(*(np.arange(n) for n in self.shape), indexing="ij")
        poses = np.stack(
            [
                self.origin[0] + ix.ravel() * position_resolution,
                self.origin[1] + iy.ravel() * position_resolution,
                -math.pi + (k.ravel() + 0.5) * 2 * math.pi / heading_bins,
            ],
            axis=1,
        )
        free = checker.free_many(poses).reshape(self.shape)
        goal = course.goal
        queue = []
        for k in range(heading_bins):
            theta = self._theta(k)
            cell = self.cell((goal.x, goal.y, theta))
            self.values[cell] = 0.0
            queue.append((0.0, cell))
        heapq.heapify(queue)
        while queue:
            cost, cell = heapq.heappop(queue)
            if cost > self.values[cell]:
                continue
            pose = self.pose(cell)
            for delta in deltas:
                previous = delta.reverse(pose)
                if not course.inside_bounds(previous[0], previous[1]):
                    continue
                previous_cell = self.cell(previous)
                candidate = cost + delta.duration
                if candidate < self.values[previous_cell] and free[previous_cell]:
                    self.values[previous_cell] = candidate
                    heapq.heappush(queue, (candidate, previous_cell))

    def _theta(self, k: int) -> float:
        return -math.pi + (k + 0.5) * 2 * math.pi / self.bins

    def cell(self, pose) -> tuple[int, int, int]:
        x, y, theta = pose
        iy = int(np.clip(round((y - self.origin[1]) / self.resolution), 0, self.shape[0] - 1))
        ix = int(np.clip(round((x - self.origin[0]) / self.resolution), 0, self.shape[1] - 1))
        k = int((theta + math.pi) / (2 * math.pi) * self.bins) % self.bins
        return iy, ix, k

    def pose(self, cell) -> tuple[float, float, float]:
        iy, ix, k = cell
        return (
            self.origin[0] + ix * self.resolution,
            self.origin[1] + iy * self.resolution,
            self._theta(k),
        )

    def __call__(self, pose) -> float:
        return float(self.values[self.cell(pose)])


class AStarPlanner:
    """A* over primitive deltas with a wavefront or reverse-wavefront heuristic."""

    def __init__(
        self,
        course: Course,
        deltas: list[PrimitiveDelta],
        heuristic: str = "wavefront",
        timeout: float = 30.0,
        max_expansions: int = 12_000,
        position_resolution: float = 0.05,
        heading_resolution: float = math.radians(10.0),
    ) -> None:
        if heuristic not in ("wavefront", "reverse"):
            raise ValueError("heuristic must be 'wavefront' or 'reverse'")
        self.course, self.deltas, self.timeout = course, deltas, timeout
        self.max_expansions = max_expansions
        self.expansions = 0  # poses expanded by the last plan
        self.position_resolution, self.heading_resolution = position_resolution, heading_resolution
        self.checker = FootprintChecker(course)
        speed = max(math.hypot(d.dx, d.dy) / d.duration for d in deltas)
        if heuristic == "wavefront":
            wave = CostMap.from_course(course, 0.05, block_ceilings=True)
            self.heuristic = lambda pose: wave.value_at(pose[0], pose[1]) / speed
        else:
            self.heuristic = ReverseWavefront(course, deltas, self.checker)

    def _key(self, pose) -> tuple[int, int, int]:
        return (
            round(pose[0] / self.position_resolution),
            round(pose[1] / self.position_resolution),
            round(pose[2] / self.heading_resolution),
        )

    def _at_goal(self, pose) -> bool:
        goal = self.course.goal
        return math.hypot(pose[0] - goal.x, pose[1] - goal.y) <= goal.radius

    def plan(self, start: tuple[float, float, float]) -> tuple[list[str], bool]:
        """Primitive names from ``start``, and whether they reach the goal (else: the best
        partial plan found before the timeout, or none if nothing is reachable)."""
        begin = time.perf_counter()
        start_h = self.heuristic(start)
        # The real robot can stop with its CoM inside a wall's footprint-inflated zone
        # (inf heuristic there): search from it anyway. Successors are still checked, so
        # a plan leaves the zone first; if none can, the plan is empty.
        counter = 0
        frontier = [(start_h if math.isfinite(start_h) else 0.0, counter, 0.0, start, None)]
        parents: dict[tuple, tuple] = {}
        closed: set[tuple] = set()
        best = (start_h, start, self._key(start))
        self.expansions = 0
        while (
            frontier
            and self.expansions < self.max_expansions
            and time.perf_counter() - begin < self.timeout
        ):
            _, _, cost, pose, parent = heapq.heappop(frontier)
            key = self._key(pose)
            if key in closed:
                continue
            closed.add(key)
            self.expansions += 1
            parents[key] = parent
            if self._at_goal(pose):
                return self._names(parents, key), True
            heuristic = self.heuristic(pose)
            if heuristic < best[0]:
                best = (heuristic, pose, key)
            for delta in self.deltas:
                following = delta.apply(pose)
                following_key = self._key(following)
                if following_key in closed or not self.checker.free(following):
                    continue
                h = self.heuristic(following)
                if not math.isfinite(h):
                    continue
                counter += 1
                heapq.heappush(
                    frontier,
                    (
                        cost + delta.duration + h,
                        counter,
                        cost + delta.duration,
                        following,
                        (key, delta.name),
                    ),
                )
        return self._names(parents, best[2]), False

    @staticmethod
    def _names(parents: dict, key) -> list[str]:
        names = []
        while parents.get(key) is not None:
            key, name = parents[key]
            names.append(name)
        return names[::-1]


class AStarController(BaseController):
    """Re-plans after every primitive and runs the plan's first one."""

    def __init__(self, planner: AStarPlanner, name: str) -> None:
        self.planner, self.name = planner, name
        self.runner: PrimitiveRunner | None = None
        self.last_plan: list[str] = []

    def reset(self, observation: Observation) -> None:
        self.runner = None

    def next_commands(self, observation: Observation) -> Decision:
        solve_time = None
        if self.runner is None or self.runner.done:
            begin = time.perf_counter()
            pose = tuple(float(v) for v in geometry.se2_pose(observation.end_caps))
            plan, _ = self.planner.plan(pose)
            solve_time = time.perf_counter() - begin
            self.last_plan = plan
            if not plan:
                # Nothing reachable: hold still for a second and try again.
                return Decision(np.zeros((100, NUM_ACTUATED_CABLES)), "astar-idle", solve_time)
            self.runner = PrimitiveRunner(plan[0])
            self.runner.start(observation)
        command = self.runner.command(observation)
        if self.runner.done:
            self.runner = None
            return Decision(np.zeros((1, NUM_ACTUATED_CABLES)), "astar-idle", solve_time)
        return Decision(command[None], self.runner.name, solve_time)
