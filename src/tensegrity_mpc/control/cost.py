"""The navigation cost of predicted rollouts (end caps ``[M, T, 6, 3]``), in metres.

``terminal_weight * V(CoM_T)`` (the terminal term) ``+ mean_t V(CoM_t)`` (the running
term) ``- goal_bonus * [CoM reaches the goal]`` ``+ BOUNDS_COST * [CoM leaves the
bounds]``, ``V`` the wavefront value of the CoM's plane position. In a blocked cell (an
obstacle's footprint inflated by the robot's) ``V`` is the value of the nearest free cell
plus ``BLOCKED_OFFSET`` plus ``BLOCKED_SLOPE`` per metre inside, so plans that leave the
inflated zone are preferred even when the robot starts in it.
"""

from __future__ import annotations

import torch

from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import Prediction

BLOCKED_OFFSET = 0.5  # m added to the nearest free cell's value in a blocked cell
BLOCKED_SLOPE = 20.0  # m of cost per m inside the blocked zone
BOUNDS_COST = 100.0  # m


class NavigationCost:
    """Cost of predicted rollouts on a course (see the module docstring)."""

    def __init__(self, course: Course, cost_map: CostMap, settings: MPPISettings) -> None:
        self.course, self.cost_map, self.settings = course, cost_map, settings

    def cost_to_go(self, com: torch.Tensor) -> torch.Tensor:
        """``V`` at plane positions ``[M, T, 2]`` (m) -> ``[M, T]`` (m)."""
        return self.cost_map.lookup(com, blocked_offset=BLOCKED_OFFSET, blocked_slope=BLOCKED_SLOPE)

    def running(self, values: torch.Tensor) -> torch.Tensor:
        """The running term from the cost-to-go along each rollout ``[M, T]`` -> ``[M]``."""
        return values.mean(dim=1)

    def terminal(self, values: torch.Tensor) -> torch.Tensor:
        """The terminal term: the weighted cost-to-go of the last step ``[M, T]`` -> ``[M]``."""
        return self.settings.terminal_weight * values[:, -1]

    def reached_goal(self, com: torch.Tensor) -> torch.Tensor:
        """Whether each rollout's CoM ``[M, T, 2]`` comes within the goal radius ``[M]``."""
        goal = torch.tensor(
            [self.course.goal.x, self.course.goal.y], dtype=com.dtype, device=com.device
        )
        return ((com - goal).norm(dim=-1) < self.course.goal.radius).any(dim=1)

    def left_bounds(self, com: torch.Tensor) -> torch.Tensor:
        """Whether each rollout's CoM ``[M, T, 2]`` leaves the course's bounds ``[M]``."""
        xmin, xmax, ymin, ymax = self.course.bounds
        return (
            (com[..., 0] < xmin)
            | (com[..., 0] > xmax)
            | (com[..., 1] < ymin)
            | (com[..., 1] > ymax)
        ).any(dim=1)

    def terms(self, prediction: Prediction) -> dict[str, torch.Tensor]:
        """The cost's terms ``[M]`` each (m): ``running``, ``terminal``, ``goal`` (the bonus,
        negative when the goal is reached) and ``bounds``; their sum is the cost."""
        com = prediction.end_caps.mean(dim=-2)[..., :2]
        values = self.cost_to_go(com)
        reached, outside = self.reached_goal(com), self.left_bounds(com)
        dtype = values.dtype
        return {
            "running": self.running(values),
            "terminal": self.terminal(values),
            "goal": -self.settings.goal_bonus * reached.to(dtype),
            "bounds": BOUNDS_COST * outside.to(dtype),
        }

    def __call__(self, prediction: Prediction, controls: torch.Tensor) -> torch.Tensor:
        """The cost ``[M]`` of ``prediction``; ``controls`` ``[M, T, 6]`` are not charged
        here (the MPPI adds its own control cost)."""
        com = prediction.end_caps.mean(dim=-2)[..., :2]  # [M, T, 2]
        values = self.cost_to_go(com)
        cost = self.terminal(values) + self.running(values)
        reached, outside = self.reached_goal(com), self.left_bounds(com)
        return (
            cost
            - self.settings.goal_bonus * reached.to(cost.dtype)
            + BOUNDS_COST * outside.to(cost.dtype)
        )
