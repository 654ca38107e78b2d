"""Tensegrity navigation: the cost, the controllers, and Algorithm 1 (hybrid MPPI).

Every controller has one interface: ``reset(observation)``, then ``next_commands(
observation) -> Decision`` (the commands for the next interval and the mode that chose
them). Beliefs come from observations only (end caps, encoders, past commands), except
for the MuJoCo-oracle MPPI, which reads the simulator's full state by design.

Navigation cost of a predicted rollout (end caps ``[M, T, 6, 3]``), in metres:
``terminal_weight * V(CoM_T) + mean_t V(CoM_t) - goal_bonus * [CoM reaches the goal]``,
``V`` the wavefront value, plus ``BOUNDS_COST`` if the CoM leaves the course bounds. In a
blocked cell (an obstacle's footprint inflated by the robot's) ``V`` is the value of the
nearest free cell plus ``BLOCKED_OFFSET`` plus ``BLOCKED_SLOPE`` per metre inside, so
plans that leave the inflated zone are preferred even when the robot starts in it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.courses import Course
from tensegrity_mpc.model.dynamics import GNNModel, Prediction, state_from_history
from tensegrity_mpc.model.environment import environment_tensors
from tensegrity_mpc.primitives import PrimitiveRunner
from tensegrity_mpc.sim.simulator import Observation

BLOCKED_OFFSET = 0.5  # m added to the nearest free cell's value in a blocked cell
BLOCKED_SLOPE = 20.0  # m of cost per m inside the blocked zone
BOUNDS_COST = 100.0  # m


@dataclass(frozen=True)
class MPPISettings:
    """The MPPI settings used for navigation (defaults follow the earlier work's timing)."""

    horizon: float = 2.0  # s
    knot: float = 0.5  # s, controls are piecewise constant over knots
    execute: float = 0.5  # s executed before re-planning
    samples: int = 128
    temperature: float = 0.005  # m, the paper's beta
    noise_sigma: float = 1.0  # exploration saturates the motors: found in simulation
    control_cost_weight: float = 0.0
    terminal_weight: float = 1.0
    goal_bonus: float = 1.0  # m
    cost_map_resolution: float = 0.02  # m
    clearance_penalty: float = 0.0  # wavefront step weight near walls (see control.costmap)
    # Stall recovery (not in the paper; 0 = off): after ``stall_time`` s of MPPI control in
    # which the CoM stays within ``stall_distance`` of where it is now, every cable is reeled
    # out for ``release_time`` s and the warm start is forgotten. Measured: greedy plans can
    # squash the robot flat (CoM 2-3 cm up instead of 8), a pose from which no 2 s plan
    # looks better than any other; reeling out stands it up again in about 1 s.
    stall_time: float = 0.0  # s
    stall_distance: float = 0.05  # m
    release_time: float = 2.0  # s

    def __post_init__(self) -> None:
        whole_knots(self.horizon, self.knot)

    @classmethod
    def from_options(
        cls, samples: int, horizon: float, clearance_penalty: float, stall_recovery: float
    ) -> MPPISettings:
        """The settings from the four that users set (command line, experiment and loop
        files, dataset manifests), the rest at their defaults; ``ValueError`` on a horizon
        that is not whole knots. ``stall_recovery`` (s) is ``stall_time``; 0 turns it off."""
        return cls(
            samples=samples,
            horizon=horizon,
            clearance_penalty=clearance_penalty,
            stall_time=stall_recovery,
        )


def whole_knots(horizon: float, knot: float = MPPISettings.knot) -> float:
    """``horizon`` (s) if it is a positive whole number of ``knot`` s, else ``ValueError``."""
    knots = round(horizon / knot)
    if knots < 1 or abs(knots * knot - horizon) > 1e-9:
        raise ValueError(f"horizon {horizon:g} s is not a whole number of {knot:g} s knots")
    return horizon


@dataclass
class Decision:
    commands: np.ndarray  # [n, 6] for the next n control periods
    mode: str  # "mppi", "cw", "ccw", "roll_forward", ...
    solve_time: float | None = None  # s spent planning, for planned intervals


class NavigationCost:
    """Cost of predicted rollouts on a course (see the module docstring)."""

    def __init__(self, course: Course, cost_map: CostMap, settings: MPPISettings) -> None:
        self.course, self.cost_map, self.settings = course, cost_map, settings

    def __call__(self, prediction: Prediction, controls: torch.Tensor) -> torch.Tensor:
        com = prediction.end_caps.mean(dim=-2)[..., :2]  # [M, T, 2]
        values = self.cost_map.lookup(
            com, blocked_offset=BLOCKED_OFFSET, blocked_slope=BLOCKED_SLOPE
        )
        goal = torch.tensor([self.course.goal.x, self.course.goal.y], dtype=com.dtype)
        reached = ((com - goal).norm(dim=-1) < self.course.goal.radius).any(dim=1)
        xmin, xmax, ymin, ymax = self.course.bounds
        outside = (
            (com[..., 0] < xmin)
            | (com[..., 0] > xmax)
            | (com[..., 1] < ymin)
            | (com[..., 1] > ymax)
        ).any(dim=1)
        s = self.settings
        cost = s.terminal_weight * values[:, -1] + values.mean(dim=1)
        return cost - s.goal_bonus * reached.to(cost.dtype) + BOUNDS_COST * outside.to(cost.dtype)


class ObservationHistory:
    """The last two observations and the recent commands: the belief's ingredients."""

    def __init__(self, command_history: int) -> None:
        self.command_history = command_history
        self.observations: list[Observation] = []
        self.commands: list[np.ndarray] = []

    def reset(self, observation: Observation) -> None:
        self.observations = [observation, observation]
        self.commands = []

    def add(self, observation: Observation, command: np.ndarray) -> None:
        self.observations = [self.observations[-1], observation]
        self.commands = ([*self.commands, np.asarray(command, dtype=float)])[
            -max(1, self.command_history) :
        ]


class Controller:
    """The shared interface."""

    name = "controller"

    def reset(self, observation: Observation) -> None: ...

    def next_commands(self, observation: Observation) -> Decision: ...

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        """Called after every executed control period."""


class MPPIController(Controller):
    """MPPI over a batched dynamics ``rollout(belief, controls) -> Prediction``."""

    name = "mppi"

    def __init__(
        self,
        course: Course,
        rollout: Callable[[object, torch.Tensor], Prediction],
        belief: Callable[[], object],
        settings: MPPISettings,
        control_period: float,
        seed: int = 0,
        cost_map: CostMap | None = None,
    ) -> None:
        self.course, self.settings, self.belief = course, settings, belief
        self.cost_map = cost_map or CostMap.from_course(
            course, settings.cost_map_resolution, settings.clearance_penalty
        )
        steps = round(settings.horizon / control_period)
        knot = round(settings.knot / control_period)
        self.execute_steps = round(settings.execute / control_period)
        self.cost = NavigationCost(course, self.cost_map, settings)
        self.mppi = MPPI(
            dynamics=rollout,
            cost=self.cost,
            nu=6,
            horizon=steps,
            num_samples=settings.samples,
            temperature=settings.temperature,
            noise_sigma=settings.noise_sigma,
            u_min=-1.0,
            u_max=1.0,
            execute_steps=self.execute_steps,
            knot_steps=knot,
            control_cost_weight=settings.control_cost_weight,
            seed=seed,
        )

    def reset(self, observation: Observation) -> None:
        self.mppi.reset()

    def next_commands(self, observation: Observation) -> Decision:
        begin = time.perf_counter()
        with torch.no_grad():
            plan = self.mppi.command(self.belief())
        elapsed = time.perf_counter() - begin
        return Decision(plan[: self.execute_steps].cpu().numpy().astype(float), "mppi", elapsed)


class GNNBelief:
    """Builds the GNN's belief from the observation history."""

    def __init__(self, model: GNNModel, course: Course, samples: int) -> None:
        self.model = model
        self.history = ObservationHistory(model.config.command_history)
        environment = environment_tensors(course, model.config.flat_ground_only)
        self.environment = environment.to("cpu", torch.float32).expand(samples)
        self.samples = samples

    def __call__(self):
        observations = self.history.observations
        caps = np.stack([o.end_caps for o in observations])[None].repeat(self.samples, 0)
        rest = np.repeat(observations[-1].rest_lengths[None], self.samples, 0)
        commands = np.array(self.history.commands).reshape(-1, 6)[None].repeat(self.samples, 0)
        return state_from_history(
            caps, rest, commands, self.model.config.command_history, self.model.dt
        )

    def rollout(self, state, controls: torch.Tensor) -> Prediction:
        return self.model.rollout(state, controls.float(), self.environment)


def gnn_mppi(
    course: Course, model: GNNModel, settings: MPPISettings, seed: int = 0
) -> tuple[MPPIController, GNNBelief]:
    belief = GNNBelief(model, course, settings.samples)
    controller = MPPIController(course, belief.rollout, belief, settings, model.dt, seed=seed)
    return controller, belief


class GNNMPPIController(Controller):
    """MPPI over the learned GNN (observations only)."""

    name = "mppi"

    def __init__(self, course: Course, model: GNNModel, settings: MPPISettings, seed: int = 0):
        self.inner, self.belief = gnn_mppi(course, model, settings, seed)
        self.cost_map = self.inner.cost_map

    def reset(self, observation: Observation) -> None:
        self.belief.history.reset(observation)
        self.inner.reset(observation)

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.belief.history.add(observation, command)

    def next_commands(self, observation: Observation) -> Decision:
        return self.inner.next_commands(observation)


class OracleMPPIController(Controller):
    """The same MPPI with the true simulator as dynamics, from the full state (an upper bound)."""

    name = "oracle-mppi"

    def __init__(self, sim, settings: MPPISettings, seed: int = 0, threads: int = 2) -> None:
        from tensegrity_mpc.model.oracle import MujocoOracle

        self.sim = sim
        oracle = MujocoOracle(sim.course, threads=threads)
        self.inner = MPPIController(
            sim.course,
            lambda state, controls: oracle.rollout(state, controls),
            lambda: sim.physics_state(),
            settings,
            sim.params.control_period,
            seed=seed,
        )
        self.cost_map = self.inner.cost_map

    def reset(self, observation: Observation) -> None:
        self.inner.reset(observation)

    def next_commands(self, observation: Observation) -> Decision:
        decision = self.inner.next_commands(observation)
        decision.mode = "oracle-mppi"
        return decision


class StallRecovery(Controller):
    """Wraps an MPPI-based controller with the stall recovery of ``MPPISettings``.

    ``forget_plan`` resets the wrapped controller's MPPI warm start after a release. Only
    MPPI decisions count towards a stall: turning primitives move the CoM little by design,
    so any other decision empties the history and a stall needs ``stall_time`` s of MPPI.
    """

    def __init__(
        self,
        inner: Controller,
        settings: MPPISettings,
        control_period: float,
        forget_plan: Callable[[], None],
    ) -> None:
        self.inner, self.settings, self.forget_plan = inner, settings, forget_plan
        self.name = inner.name
        self.release_steps = max(1, round(settings.release_time / control_period))
        self.history: list[tuple[float, np.ndarray]] = []  # MPPI decisions: (time s, CoM [2] m)
        self.releases = 0

    def reset(self, observation: Observation) -> None:
        self.inner.reset(observation)
        self.history = []
        self.releases = 0

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.inner.observe(observation, command)

    def stalled(self, now: float, com: np.ndarray) -> bool:
        """Whether the last ``stall_time`` s were all MPPI and the CoM stayed near ``com``."""
        if not self.history or self.history[0][0] > now - self.settings.stall_time + 1e-9:
            return False  # less than a whole window of MPPI since the start, a turn or a release
        points = np.array([point for _, point in self.history])
        return bool(np.all(np.linalg.norm(points - com, axis=1) < self.settings.stall_distance))

    def next_commands(self, observation: Observation) -> Decision:
        now = observation.time
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        if self.stalled(now, com):
            self.history, self.releases = [], self.releases + 1
            self.forget_plan()
            return Decision(np.full((self.release_steps, 6), -1.0), "release")
        decision = self.inner.next_commands(observation)
        if decision.mode not in MPPI_MODES:
            self.history = []
            return decision
        self.history.append((now, com))
        # Keep one entry older than the window: it shows the window is whole.
        while len(self.history) > 1 and self.history[1][0] <= now - self.settings.stall_time:
            self.history.pop(0)
        return decision


MPPI_MODES = ("mppi", "oracle-mppi")


def turn_choice(heading: np.ndarray, descent: np.ndarray, alpha: float) -> str:
    """Algorithm 1's switch: ``"mppi"`` when the heading or its opposite is within
    ``alpha`` (rad) of the descent direction, else ``"ccw"`` or ``"cw"``.

    The signed differences are taken towards the descent direction from the heading and
    from its opposite; the smaller in magnitude decides (the algorithm's ``min``). A
    positive difference (descent counter-clockwise of the nearer rolling direction) in
    ``(alpha, pi/2]`` turns ``ccw``; a negative one turns ``cw``. (The paper's figure
    caption names the turns the other way round; the algorithm's rule is the one that
    turns towards the descent direction, so it is the one followed.)
    """
    if np.linalg.norm(descent) < 1e-12:
        return "mppi"
    forward = math.atan2(heading[0] * descent[1] - heading[1] * descent[0], heading @ descent)
    backward = math.atan2(-heading[0] * descent[1] + heading[1] * descent[0], -heading @ descent)
    difference = forward if abs(forward) <= abs(backward) else backward
    if abs(difference) <= alpha:
        return "mppi"
    return "ccw" if alpha < difference <= math.pi / 2 else "cw"


class HybridController(Controller):
    """Hybrid MPPI (Algorithm 1): MPPI when aligned with the cost descent, else turns."""

    name = "hybrid"

    def __init__(
        self,
        mppi: Controller,
        cost_map: CostMap,
        course: Course,
        radius: float = 0.3,
        alpha: float = math.radians(45.0),
    ) -> None:
        self.mppi, self.cost_map, self.course = mppi, cost_map, course
        self.radius, self.alpha = radius, alpha
        self.primitive: PrimitiveRunner | None = None

    def reset(self, observation: Observation) -> None:
        self.mppi.reset(observation)
        self.primitive = None

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.mppi.observe(observation, command)

    def next_commands(self, observation: Observation) -> Decision:
        if self.primitive is not None:
            command = self.primitive.command(observation)
            if not self.primitive.done:
                return Decision(command[None], self.primitive.name)
            self.primitive = None
        com = geometry.robot_center_of_mass(observation.end_caps)[:2]
        goal = np.array([self.course.goal.x, self.course.goal.y])
        near_goal = np.linalg.norm(com - goal) < self.radius + self.course.goal.radius
        descent = self.cost_map.descent_direction(com, self.radius)
        choice = (
            "mppi"
            if near_goal
            else turn_choice(geometry.heading_vector(observation.end_caps), descent, self.alpha)
        )
        if choice == "mppi":
            return self.mppi.next_commands(observation)
        self.primitive = PrimitiveRunner(choice)
        self.primitive.start(observation)
        return Decision(self.primitive.command(observation)[None], choice)
