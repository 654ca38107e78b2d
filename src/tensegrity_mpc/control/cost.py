"""The navigation cost of predicted rollouts (end caps ``[M, T, 6, 3]``), in metres.

``terminal_weight * V(CoM_T)`` (the terminal term) ``+ mean_t V(CoM_t)`` (the running
term) ``- goal_bonus * [CoM reaches the goal]`` ``+ BOUNDS_COST * [CoM leaves the
bounds]``, ``V`` the wavefront value of the CoM's plane position. In a blocked cell (an
obstacle's footprint inflated by the robot's) ``V`` is the value of the nearest free cell
plus ``BLOCKED_OFFSET`` plus ``BLOCKED_SLOPE`` per metre inside, so plans that leave the
inflated zone are preferred even when the robot starts in it.

Two terms read the body, not only its CoM (``control.body``; each off at weight 0, the
paper's cost): ``body_weight * mean_t (end-cap depth into walls and ceilings)`` and
``heading_weight * mean_t (1 - |cos(heading, descent)|)`` (or of the angle over 90
degrees: ``heading_measure``), and ``heading_terminal_weight`` x the same misalignment at
the last step (a heading-aware cost-to-go: what the turn still to come would cost); with
``heading_off_under_ceilings`` both are 0 at steps whose CoM is within the footprint
radius of a ceiling's footprint (with ``heading_cosine_under_ceilings`` they measure the
misalignment by ``1 - |cos|`` there); with ``heading_on_slopes`` they measure the
misalignment by ``1 - |cos|`` (``"cosine"``) where the ground under the CoM slopes more
than ``costmap.HILL_ROLL_GRADE`` (``"cosine-uphill"``: only where the cost map's descent
climbs it), or are 0 there (``"off"``) more than the footprint radius from the slope's
edge.
"""

from __future__ import annotations

import numpy as np
import torch

from tensegrity_mpc.control.body import BodyClearance, descent_cosine, measured_misalignment
from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE, CostMap
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import Prediction
from tensegrity_mpc.robot import RobotParameters

BLOCKED_OFFSET = 0.5  # m added to the nearest free cell's value in a blocked cell
BLOCKED_SLOPE = 20.0  # m of cost per m inside the blocked zone
BOUNDS_COST = 100.0  # m
#: The body term reads every 5th predicted step (50 ms at the 10 ms control period): the
#: body moves millimetres in between, and all 200 steps cost 11 ms of a 130 ms solve
#: against 2.5 ms (measured, 128 samples x 2 s, 4 walls, one thread).
BODY_STRIDE = 5


class NavigationCost:
    """Cost of predicted rollouts on a course (see the module docstring)."""

    def __init__(
        self,
        course: Course,
        cost_map: CostMap,
        settings: MPPISettings,
        end_cap_radius: float = RobotParameters().end_cap_radius,
    ) -> None:
        self.course, self.cost_map, self.settings = course, cost_map, settings
        self.body = BodyClearance(course, end_cap_radius)
        # [ny, nx] bool on the cost map's grid: where the heading terms are off, and where
        # they measure the misalignment by the cosine (None: nowhere).
        self.heading_off: torch.Tensor | None = None
        self.heading_cosine: torch.Tensor | None = None
        off = np.zeros(cost_map.shape, dtype=bool)
        ceilings = [box for box in course.boxes if box.kind == "ceiling"]
        if settings.heading_off_under_ceilings and ceilings:
            off |= cost_map.footprint_mask(ceilings, settings.footprint_radius)
        # Where the measure is the cosine everywhere, measuring by the cosine changes nothing.
        cosine = np.zeros(cost_map.shape, dtype=bool)
        measured_by_angle = settings.heading_measure != "cosine"
        if settings.heading_cosine_under_ceilings and ceilings and measured_by_angle:
            # Under a ceiling the angle measure charges a squeezed body's swings (20-40
            # degrees) so much that no plan beats standing at the block's edge
            # (low_clearance with the cost-to-go: 1 of 5); with no terms there the
            # robot turned 90 degrees under the block and stood at its far edge.
            cosine |= cost_map.footprint_mask(ceilings, settings.footprint_radius)
        if settings.heading_on_slopes == "off":
            # Not within the footprint radius of the slope's end: a robot that arrives at
            # the top across the descent must still be told to turn (without this margin
            # two of two incline episodes stood at the ramp's top edge, 0.5-0.8 m short).
            off |= cost_map.sloping_mask(course, HILL_ROLL_GRADE, settings.footprint_radius)
        elif settings.heading_on_slopes != "same" and measured_by_angle:
            # No margin: the cosine still charges a robot across the descent (at the
            # ramp's foot, inside a margin, one of two incline episodes sat for 240 s).
            # Uphill only: down a slope the angle measure is what turns the robot towards
            # a wall's end (the 3D course's final wall, below its ramp down).
            climbing = None
            if settings.heading_on_slopes == "cosine-uphill":
                climbing = cost_map.climbing_mask(course, HILL_ROLL_GRADE)
                cosine |= climbing
            else:
                cosine |= cost_map.sloping_mask(course, HILL_ROLL_GRADE)
            if settings.heading_cosine_past_climbs > 0:
                # Past the top too: where the measure changes at a ramp's lip, a plan over
                # it with the heading 60 degrees off pays up to 0.17 m more in the running
                # term and 0.08 m in the terminal one than a plan that stays below, more
                # than the few centimetres it gains (two of seven incline episodes with the
                # cosine uphill rocked at the lip until the limit).
                cosine |= cost_map.beyond_climbs_mask(
                    course, HILL_ROLL_GRADE, settings.heading_cosine_past_climbs, climbing
                )
        if cosine.any():
            self.heading_cosine = torch.as_tensor(cosine)
        if off.any():
            self.heading_off = torch.as_tensor(off)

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

    def body_term(self, end_caps: torch.Tensor) -> torch.Tensor:
        """``body_weight`` x the mean over steps (every ``BODY_STRIDE``-th) of the end caps'
        depth into walls and ceilings, for end caps ``[M, T, 6, 3]`` -> ``[M]`` (m)."""
        depth = self.body.penetration(end_caps, stride=BODY_STRIDE)
        return self.settings.body_weight * depth.mean(dim=1)

    def heading_terms(self, end_caps: torch.Tensor, com: torch.Tensor) -> dict[str, torch.Tensor]:
        """The heading terms whose weights are not 0, ``[M]`` each (m), for end caps
        ``[M, T, 6, 3]`` and CoM ``[M, T, 2]``: ``heading``, ``heading_weight`` x the mean
        over steps of the misalignment (``1 - |cos|``, or the angle over 90 degrees:
        ``heading_measure``) between the heading and the cost map's descent at the CoM;
        ``heading_terminal``, ``heading_terminal_weight`` x the same at the last step (a
        turn that ends within the horizon gets its whole worth there, where the mean
        gives it a part). One misalignment serves both; the last step alone is looked up
        where only the terminal term is on. Both are 0 at steps whose CoM lies where
        ``heading_off`` is set (near ceilings, with ``heading_off_under_ceilings``: a body
        squeezed flat under a ceiling swings its rod axes, whose mean is the heading,
        without turning; on slopes, with ``heading_on_slopes = "off"``: a roll up a slope
        gains a few centimetres per plan, less than the terms charge for its wobble).
        With ``heading_on_slopes = "cosine"`` the misalignment on slopes is ``1 - |cos|``
        (flat near 0: the wobble costs little, a robot across the slope still pays); with
        ``"cosine-uphill"`` only where the descent climbs the slope."""
        weight, terminal_weight = (
            self.settings.heading_weight,
            self.settings.heading_terminal_weight,
        )
        if weight <= 0 and terminal_weight <= 0:
            return {}
        steps = slice(None) if weight > 0 else slice(-1, None)
        descent = self.cost_map.descent_lookup(com[:, steps])
        # The headings once for both measures (again would cost about 10 ms a solve at
        # 128 samples x 4 s, one thread).
        cosine = descent_cosine(end_caps[:, steps], descent)
        measure = measured_misalignment(cosine, descent, self.settings.heading_measure)
        if self.heading_cosine is not None:
            self.heading_cosine = self.heading_cosine.to(com.device)  # a no-op once moved
            on_slope = self.cost_map.nearest_cell(self.heading_cosine, com[:, steps])
            measure = torch.where(on_slope, measured_misalignment(cosine, descent), measure)
        if self.heading_off is not None:
            self.heading_off = self.heading_off.to(com.device)  # a no-op once moved
            off = self.cost_map.nearest_cell(self.heading_off, com[:, steps])
            measure = measure.masked_fill(off, 0.0)
        terms = {}
        if weight > 0:
            terms["heading"] = weight * measure.mean(dim=1)
        if terminal_weight > 0:
            terms["heading_terminal"] = terminal_weight * measure[:, -1]
        return terms

    def terms(self, prediction: Prediction) -> dict[str, torch.Tensor]:
        """The cost's terms ``[M]`` each (m): ``running``, ``terminal``, ``goal`` (the bonus,
        negative when the goal is reached), ``bounds``, and ``body``, ``heading`` and
        ``heading_terminal`` where their weights are not 0; their sum is the cost."""
        end_caps = prediction.end_caps
        com = end_caps.mean(dim=-2)[..., :2]  # [M, T, 2]
        values = self.cost_to_go(com)
        reached, outside = self.reached_goal(com), self.left_bounds(com)
        dtype = values.dtype
        terms = {
            "running": self.running(values),
            "terminal": self.terminal(values),
            "goal": -self.settings.goal_bonus * reached.to(dtype),
            "bounds": BOUNDS_COST * outside.to(dtype),
        }
        if self.settings.body_weight > 0:
            terms["body"] = self.body_term(end_caps)
        terms.update(self.heading_terms(end_caps, com))
        return terms

    def __call__(self, prediction: Prediction, controls: torch.Tensor) -> torch.Tensor:
        """The cost ``[M]`` of ``prediction``; ``controls`` ``[M, T, 6]`` are not charged
        here (the MPPI adds its own control cost)."""
        return total_cost(self.terms(prediction))


def total_cost(terms: dict[str, torch.Tensor]) -> torch.Tensor:
    """The sum of ``NavigationCost.terms`` ``[M]`` each -> ``[M]`` (m), added in the terms'
    order: a caller holding the terms gets the cost ``NavigationCost`` gives, to the bit."""
    total = None
    for value in terms.values():
        total = value if total is None else total + value
    return total
