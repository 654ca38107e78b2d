"""``tensegrity_mpc/Navigate-v0``: the navigation task as a Gymnasium environment.

The robot observes what the real one does (end caps and cable encoders, no hidden
simulator state) and is driven by its six cable motors. One ``step`` holds the action
for ``control_periods`` control periods of 10 ms.

**Observation** (``Box``, float32), in a frame with the world's axes and its origin at
the robot's centre of mass (CoM) on the ground plane, in this order:

=========  =====  ==============================================================
slice      size   what (unit, bounds)
=========  =====  ==============================================================
0:18       18     end caps ``[6, 3]`` row-major: x, y relative to the CoM (m, +-1),
                  z above the world origin (m, +-``HEIGHT_BOUND``)
18:24      6      cable encoders: the actuated cables' rest lengths (m, [0, 1])
24:30      6      the last action applied (motor commands, [-1, 1])
30:32      2      the goal relative to the CoM, x and y (m, +-``GOAL_BOUND``)
32:        k * k  only with ``local_map=True``: the wavefront cost-to-go on a k x k
                  grid (``local_map_size``, spacing ``local_map_spacing`` m) centred
                  on the CoM, less its value at the CoM (m, +-``MAP_BOUND``; walls
                  count as a large finite cost)
=========  =====  ==============================================================

**Action**: the six cable commands in [-1, 1] (``+1`` reels a cable in at full speed).
An action of another shape, or outside the bounds, is refused with a ``ValueError``.

**Reward**: the progress of the CoM along the course's wavefront cost-to-go (metres to
the goal around the walls, the paper's Algorithm 2 without clearance penalty), plus
``goal_bonus`` when the CoM reaches the goal and less ``bounds_penalty`` when it leaves
the course's bounds. ``terminated`` at the goal or out of bounds (or when MuJoCo
diverges, ``info["unstable"]``); ``truncated`` at the course's time limit (or
``time_limit`` s, if shorter).

**Seeding**: ``reset(seed=...)`` seeds everything: the start face, and for a ``NAME_random``
course the variant drawn at that reset (domain randomisation: a new variant each reset).
The same seed gives the same episode for the same actions.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from tensegrity_mpc import geometry

# Walls count on the local map and in the reward as in MPPI's cost: the nearest free
# cell's value plus an offset and a slope per metre inside.
from tensegrity_mpc.control.cost import BLOCKED_OFFSET, BLOCKED_SLOPE
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.courses.variants import VARIANT_SUFFIX
from tensegrity_mpc.envs import ENV_ID
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES
from tensegrity_mpc.sim import TensegritySim

HEIGHT_BOUND = 10.0  # m: course coordinates are far smaller (courses.schema)
GOAL_BOUND = 300.0  # m: two course spans of the largest allowed coordinates
MAP_BOUND = 50.0  # m of cost-to-go difference
SEED_DRAW = 2**31  # the range of the seeds drawn for the simulator and the variants
RENDER_MODES = ("rgb_array",)


class NavigateEnv(gymnasium.Env):
    """The tensegrity navigation task (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(
        self,
        course: str = "flat_obstacles",
        control_periods: int = 10,
        local_map: bool = False,
        local_map_size: int = 9,
        local_map_spacing: float = 0.1,
        time_limit: float | None = None,
        goal_bonus: float = 1.0,
        bounds_penalty: float = 1.0,
        render_mode: str | None = None,
        camera: str = "follow",
    ) -> None:
        if not isinstance(control_periods, int) or control_periods < 1:
            raise ValueError(f"control_periods must be a whole number >= 1, got {control_periods}")
        if local_map and (not isinstance(local_map_size, int) or local_map_size < 1):
            raise ValueError(f"local_map_size must be a whole number >= 1, got {local_map_size}")
        if not (math.isfinite(local_map_spacing) and local_map_spacing > 0):
            raise ValueError(f"local_map_spacing must be > 0 m, got {local_map_spacing}")
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"time_limit must be > 0 s, got {time_limit}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.course_name = str(course)
        self.randomized = self.course_name.endswith(VARIANT_SUFFIX)
        self.course = load_course(self.course_name)  # unknown names fail here, in one line
        self.control_periods = control_periods
        self.local_map, self.local_map_size = local_map, local_map_size
        self.local_map_spacing = local_map_spacing
        self.time_limit = time_limit
        self.goal_bonus, self.bounds_penalty = goal_bonus, bounds_penalty
        self.render_mode, self.camera = render_mode, camera
        self.sim: TensegritySim | None = None
        self.cost_map: CostMap | None = None
        self._renderer = None
        self._last_action = np.zeros(NUM_ACTUATED_CABLES)
        self._value = 0.0

        size = 32 + (local_map_size**2 if local_map else 0)
        low = np.empty(size, dtype=np.float32)
        high = np.empty(size, dtype=np.float32)
        caps_low = np.tile([-1.0, -1.0, -HEIGHT_BOUND], 6)
        low[:18], high[:18] = caps_low, -caps_low
        low[18:24], high[18:24] = 0.0, 1.0
        low[24:30], high[24:30] = -1.0, 1.0
        low[30:32], high[30:32] = -GOAL_BOUND, GOAL_BOUND
        low[32:], high[32:] = -MAP_BOUND, MAP_BOUND
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(NUM_ACTUATED_CABLES,), dtype=np.float32)
        if local_map:
            offsets = local_map_spacing * (np.arange(local_map_size) - (local_map_size - 1) / 2)
            grid_x, grid_y = np.meshgrid(offsets, offsets)
            self._map_offsets = np.stack([grid_x.ravel(), grid_y.ravel()], axis=1)

    # Gymnasium's API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode; ``options={"face": k}`` starts on side face ``k`` (0-5)."""
        super().reset(seed=seed)
        face = (options or {}).get("face")
        sim_seed = int(self.np_random.integers(SEED_DRAW))
        if self.randomized or self.sim is None:
            if self.randomized:
                variant = int(self.np_random.integers(SEED_DRAW))
                self.course = load_course(self.course_name, variant_seed=variant)
            self._close_renderer()
            self.sim = TensegritySim(self.course, seed=sim_seed, face=face)
            self.cost_map = CostMap.from_settings(self.course, MPPISettings())  # no penalty
            self._filled = self.cost_map.filled_values(BLOCKED_OFFSET, BLOCKED_SLOPE)
        observation = self.sim.reset(seed=sim_seed, face=face)
        self._last_action = np.zeros(NUM_ACTUATED_CABLES)
        com = geometry.robot_center_of_mass(observation.end_caps)
        self._value = self._cost_to_go(com[:2])
        return self._observation(observation), self._info(com)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        command = np.asarray(action, dtype=float)
        if command.shape != (NUM_ACTUATED_CABLES,):
            raise ValueError(
                f"an action is {NUM_ACTUATED_CABLES} cable commands, got shape {command.shape}"
            )
        if not np.all(np.isfinite(command)) or np.any(np.abs(command) > 1.0):
            raise ValueError(f"cable commands must be finite and within [-1, 1], got {command}")
        course = self.course
        goal = np.array([course.goal.x, course.goal.y])
        limit = (
            course.time_limit
            if self.time_limit is None
            else min(course.time_limit, self.time_limit)
        )
        reached = left = False
        for _ in range(self.control_periods):
            observation = self.sim.step(command)
            com = geometry.robot_center_of_mass(observation.end_caps)
            reached = bool(np.linalg.norm(com[:2] - goal) <= course.goal.radius)
            left = not course.inside_bounds(*com[:2])
            if reached or left or self.sim.unstable or self.sim.time >= limit - 1e-9:
                break
        self._last_action = command
        value = self._cost_to_go(com[:2])
        reward = self._value - value
        self._value = value
        if reached:
            reward += self.goal_bonus
        if left:
            reward -= self.bounds_penalty
        terminated = reached or left or self.sim.unstable
        truncated = not terminated and self.sim.time >= limit - 1e-9
        info = self._info(com)
        info.update(goal_reached=reached, left_bounds=left, unstable=self.sim.unstable)
        return self._observation(observation), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB frame ``[480, 640, 3]`` (uint8) with ``render_mode="rgb_array"``."""
        if self.render_mode is None or self.sim is None:
            return None
        if self._renderer is None:
            from tensegrity_mpc.sim.render import SimRenderer

            self._renderer = SimRenderer(self.sim)
        return self._renderer.frame(self.camera)

    def close(self) -> None:
        self._close_renderer()

    # Helpers ------------------------------------------------------------------------------
    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _cost_to_go(self, points: np.ndarray) -> np.ndarray | float:
        """The filled cost-to-go (m) at plane points ``[..., 2]``, nearest cell."""
        values = self._filled[self.cost_map.cells_of(points)]
        return float(values) if np.ndim(values) == 0 else values

    def _observation(self, observation) -> np.ndarray:
        end_caps = observation.end_caps
        com = geometry.robot_center_of_mass(end_caps)
        relative = end_caps - np.array([com[0], com[1], 0.0])
        goal = np.array([self.course.goal.x, self.course.goal.y]) - com[:2]
        parts = [relative.ravel(), observation.rest_lengths, self._last_action, goal]
        if self.local_map:
            around = self._cost_to_go(com[:2] + self._map_offsets) - self._value
            parts.append(np.asarray(around))
        vector = np.concatenate(parts).astype(np.float32)
        return np.clip(vector, self.observation_space.low, self.observation_space.high)

    def _info(self, com: np.ndarray) -> dict[str, Any]:
        goal = np.array([self.course.goal.x, self.course.goal.y])
        return {
            "time": self.sim.time,
            "com": com.copy(),
            "distance_to_goal": float(np.linalg.norm(com[:2] - goal)),
            "cost_to_go": self._value,
            "course": self.course.name,
        }


__all__ = ["ENV_ID", "NavigateEnv"]
