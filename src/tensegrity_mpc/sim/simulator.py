"""``TensegritySim``: the three-bar tensegrity on a course, in MuJoCo.

The simulator exposes what the real robot observes (end-cap positions as from a camera
tracker, and the actuated cables' rest lengths as the motor encoders report them) through
``observation()``, and the full MuJoCo state separately (``state()``,
``physics_state()``) for evaluation and oracles; learned models must use observations only.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.courses.schema import Course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.interfaces import Observation
from tensegrity_mpc.robot import (
    ACTUATED_CABLE_END_CAPS,
    NUM_ACTUATED_CABLES,
    NUM_RODS,
    PASSIVE_TENDON_END_CAPS,
    RobotParameters,
)
from tensegrity_mpc.sim.mjcf import GOAL_MARKER_RADIUS, build_mjcf
from tensegrity_mpc.sim.rest_poses import (
    configure_damping,
    end_cap_site_ids,
    rest_poses,
    set_rod_poses,
)

#: The state that fully determines the future given the commands (warm start included,
#: so that a restored state continues bit for bit).
PHYSICS_STATE = (
    mujoco.mjtState.mjSTATE_TIME
    | mujoco.mjtState.mjSTATE_PHYSICS
    | mujoco.mjtState.mjSTATE_WARMSTART
)
PLACEMENT_CLEARANCE = 0.002  # m, gap left under the lowest end cap when placing the robot
#: Points along each rod, ends included, at which the placed start pose is checked against
#: the course's ceilings: 12 over a 0.33 m rod are 3 cm apart, less than a ceiling is thick.
ROD_CHECK_POINTS = 12
#: MuJoCo's warnings of a diverged state; on each it resets the data to the model's
#: default pose (so an episode would go on from a teleported robot, with its clock at 0).
UNSTABLE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def end_caps_from_qpos(qpos: np.ndarray, rod_length: float) -> np.ndarray:
    """End caps ``[..., 6, 3]`` (m) from free-joint poses ``[..., 3, 7]`` (centre, quaternion).

    Only each rod's local z axis is needed; MuJoCo keeps free-joint quaternions normalised
    when it integrates. Hot path (every control period), hence no full rotation matrices.
    """
    w, x, y, z = qpos[..., 3], qpos[..., 4], qpos[..., 5], qpos[..., 6]
    half_axis = np.stack((x * z + w * y, y * z - w * x, 0.5 - (x * x + y * y)), axis=-1)
    half_axis *= rod_length  # 2 * (rod_length / 2) for the z-axis formula
    centres = qpos[..., :3]
    end_caps = np.empty((*qpos.shape[:-2], 2 * NUM_RODS, 3))
    end_caps[..., 0::2, :] = centres - half_axis
    end_caps[..., 1::2, :] = centres + half_axis
    return end_caps


@dataclass(frozen=True)
class ObservationNoise:
    """Standard deviations of the zero-mean Gaussian noise added to observations."""

    end_cap_std: float = 0.0  # m, per coordinate of each end cap
    rest_length_std: float = 0.0  # m, per encoder reading

    def __post_init__(self) -> None:
        if self.end_cap_std < 0 or self.rest_length_std < 0:
            raise ValueError("noise standard deviations must be >= 0")


@dataclass(frozen=True)
class RodState:
    """Full rigid-body state of the rods (world frame, SI units).

    ``positions`` ``[3, 3]`` (m, rod centres), ``orientations`` ``[3, 4]`` (unit
    quaternions w, x, y, z; each rod's local +z runs from its left to its right end),
    ``linear_velocities`` ``[3, 3]`` (m/s), ``angular_velocities`` ``[3, 3]`` (rad/s).
    """

    positions: np.ndarray
    orientations: np.ndarray
    linear_velocities: np.ndarray
    angular_velocities: np.ndarray


class TensegritySim:
    """The robot on ``course``, stepped at the control period (0.01 s by default).

    Args:
        course: the course (``tensegrity_mpc.courses.load_course``).
        seed: seeds the resting-face choice and the observation noise.
        params: robot parameters; the defaults model the real robot.
        noise: observation noise; none by default.
        face: index into ``faces()`` of the side face to rest on at reset; ``None``
            chooses one from the seed.
        settle_time: seconds simulated with the cables held after placing the robot,
            so that ``reset`` returns a robot at rest.
    """

    def __init__(
        self,
        course: Course,
        seed: int = 0,
        params: RobotParameters | None = None,
        noise: ObservationNoise | None = None,
        face: int | None = None,
        settle_time: float = 1.0,
    ) -> None:
        self.course = course
        self.params = params or RobotParameters()
        self.noise = noise or ObservationNoise()
        self.settle_time = float(settle_time)
        self._seed = int(seed)
        self._face_option = face
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.params, course))
        configure_damping(self.model, self.params)
        self.data = mujoco.MjData(self.model)
        self._site_ids = end_cap_site_ids(self.model)
        self._rest_poses = rest_poses(self.params)
        self._cable_speed = self.params.max_cable_speed
        self._passive_rest = self.params.passive_rest_lengths()
        pairs = np.array(ACTUATED_CABLE_END_CAPS + PASSIVE_TENDON_END_CAPS)
        self._cable_end_caps = (pairs[:, 0], pairs[:, 1])
        self._rng = np.random.default_rng(self._seed)
        self._observation: Observation | None = None
        self.unstable = False  # see ``step``
        self.face: int = 0
        self._place_goal_marker()

    # Set-up ------------------------------------------------------------------------------
    def faces(self) -> list[tuple[int, int, int]]:
        """The side faces the robot can rest on, as end-cap index triples."""
        return [face for face, _ in self._rest_poses]

    def terrain_height(self, x: float, y: float) -> float:
        """Height (m) of the walkable surface under (x, y): the ground (terrain) or a box
        top.

        Ceilings are ignored (the robot goes under them).
        """
        height = float(self.course.ground_height(x, y))
        for box in self.course.boxes:
            if box.kind == "ceiling":
                continue
            extent = box.vertical_extent(x, y)
            if extent is not None:
                height = max(height, extent[1])
        return height

    def _place_goal_marker(self) -> None:
        goal = self.course.goal
        ground = self.terrain_height(goal.x, goal.y)
        for name, z in (("goal", ground + GOAL_MARKER_RADIUS), ("goal_region", ground + 0.002)):
            site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
            self.model.site_pos[site, 2] = z

    def reset(self, seed: int | None = None, face: int | None = None) -> Observation:
        """Place the robot at rest on the course's start pose and return the observation.

        ``seed`` re-seeds the face choice and noise; ``face`` overrides the face option.
        """
        if seed is not None:
            self._seed = int(seed)
        self._rng = np.random.default_rng(self._seed)
        chosen = face if face is not None else self._face_option
        if chosen is None:
            chosen = int(self._rng.integers(len(self._rest_poses)))
        if not 0 <= chosen < len(self._rest_poses):
            raise ValueError(f"face must be in [0, {len(self._rest_poses)}), got {chosen}")
        self.face = chosen
        start = self.course.start
        local = self._rest_poses[chosen][1]
        world = local @ geometry.rotation_about_z(start.heading).T + [start.x, start.y, 0.0]
        ground = np.array([self.terrain_height(x, y) for x, y in world[:, :2]])
        lift = np.max(ground + self.params.end_cap_radius + PLACEMENT_CLEARANCE - world[:, 2])
        world[:, 2] += lift
        self._check_clear_of_ceilings(world)
        mujoco.mj_resetData(self.model, self.data)
        set_rod_poses(self.data, world)
        self.data.act[:] = self.params.initial_rest_lengths()
        self.data.ctrl[:] = 0.0
        settle_steps = round(self.settle_time / self.params.physics_timestep)
        if settle_steps:
            mujoco.mj_step(self.model, self.data, nstep=settle_steps)
        self.data.time = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.unstable = self._diverged()
        return self._observe()

    def _check_clear_of_ceilings(self, end_caps: np.ndarray) -> None:
        """Raise ``UserError`` when the robot placed at rest, end caps ``[6, 3]`` (m), would
        pass through a ceiling: a start under a ceiling lower than the resting robot
        (MuJoCo would push the rods out through the block, not squeeze the body under it)."""
        ceilings = [box for box in self.course.boxes if box.kind == "ceiling"]
        if not ceilings:
            return
        along = np.linspace(0.0, 1.0, ROD_CHECK_POINTS)[:, None]
        radius = self.params.end_cap_radius
        for rod in range(NUM_RODS):
            first, second = end_caps[2 * rod], end_caps[2 * rod + 1]
            for x, y, z in first + along * (second - first):
                for box in ceilings:
                    extent = box.vertical_extent(x, y, margin=radius)
                    if extent is not None and extent[0] < z < extent[1]:
                        start = self.course.start
                        raise UserError(
                            f"course {self.course.name!r}: the robot at rest at its start"
                            f" ({start.x:g}, {start.y:g}) m reaches"
                            f" {end_caps[:, 2].max() + radius:.3f} m up, into ceiling"
                            f" {box.name!r} (its underside {extent[0] + radius:.3f} m up"
                            " there); move the start out from under it"
                        )

    def _diverged(self) -> bool:
        return any(self.data.warning[int(w)].number > 0 for w in UNSTABLE_WARNINGS)

    # Stepping ----------------------------------------------------------------------------
    def step(self, u: np.ndarray) -> Observation:
        """Apply motor commands ``u`` ``[6]`` in [-1, 1] for one control period.

        ``u > 0`` reels a cable in (its rest length shortens) at up to
        ``params.max_cable_speed`` m/s; rest lengths stay within the motor limits.
        """
        command = np.asarray(u, dtype=float).reshape(-1)
        if command.shape != (NUM_ACTUATED_CABLES,):
            raise ValueError(f"u must have {NUM_ACTUATED_CABLES} entries, got {command.size}")
        if not np.isfinite(command).all():
            raise ValueError("u must be finite")
        np.clip(command, -1.0, 1.0, out=self.data.ctrl)
        self.data.ctrl *= -self._cable_speed
        mujoco.mj_step(self.model, self.data, nstep=self.params.substeps)
        # ``unstable``: the simulation diverged since ``reset`` (MuJoCo reset the state);
        # what follows is not this episode any more and must not be used as one.
        self.unstable = self.unstable or self._diverged()
        return self._observe()

    @property
    def time(self) -> float:
        """Seconds since the end of ``reset``."""
        return float(self.data.time)

    # Observations and state ------------------------------------------------------------
    def _rod_frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rod centres ``[3, 3]``, quaternions ``[3, 4]`` and rotations ``[3, 3, 3]``.

        Read from ``qpos``, not from MuJoCo's derived ``xpos``: after ``mj_step`` those
        hold the state before the last integration, one physics step stale.
        """
        qpos = self.data.qpos.reshape(NUM_RODS, 7)
        quaternions = qpos[:, 3:] / np.linalg.norm(qpos[:, 3:], axis=1, keepdims=True)
        w, x, y, z = quaternions.T
        rotations = np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
            ],
            axis=1,
        )
        return qpos[:, :3].copy(), quaternions, rotations

    def true_end_caps(self) -> np.ndarray:
        """Noise-free end-cap positions ``[6, 3]`` (m), of the current state."""
        return end_caps_from_qpos(self.data.qpos.reshape(NUM_RODS, 7), self.params.rod_length)

    def true_rest_lengths(self) -> np.ndarray:
        """Noise-free actuated cable rest lengths ``[6]`` (m): the motors' state."""
        return self.data.act.copy()

    def _observe(self) -> Observation:
        end_caps = self.true_end_caps()
        rest = self.true_rest_lengths()
        if self.noise.end_cap_std > 0:
            end_caps = end_caps + self._rng.normal(0.0, self.noise.end_cap_std, end_caps.shape)
        if self.noise.rest_length_std > 0:
            rest = rest + self._rng.normal(0.0, self.noise.rest_length_std, rest.shape)
        self._observation = Observation(time=self.time, end_caps=end_caps, rest_lengths=rest)
        return self._observation

    def observation(self) -> Observation:
        """The latest observation (from ``reset`` or ``step``)."""
        if self._observation is None:
            raise RuntimeError("call reset() before observation()")
        return self._observation

    def state(self) -> RodState:
        """The rods' full rigid-body state (hidden from learned models)."""
        centres, quaternions, rotations = self._rod_frames()
        qvel = self.data.qvel.reshape(NUM_RODS, 6)
        # Free joints report angular velocity in the body frame: rotate it to the world.
        angular = np.einsum("rij,rj->ri", rotations, qvel[:, 3:])
        return RodState(
            positions=centres,
            orientations=quaternions,
            linear_velocities=qvel[:, :3].copy(),
            angular_velocities=angular,
        )

    def cable_tensions(self) -> np.ndarray:
        """Tension ``[9]`` (N) of the 6 actuated cables then the 3 tendons; never negative.

        The same force laws MuJoCo applies (see ``mjcf``), evaluated at the current state:
        ``k (length - rest)`` while taut, exactly zero while slack.
        """
        lengths = self.cable_lengths()
        params = self.params
        stretch = lengths[:NUM_ACTUATED_CABLES] - self.data.act
        actuated = np.clip(params.actuated_stiffness * stretch, 0.0, params.max_cable_force)
        passive_stretch = lengths[NUM_ACTUATED_CABLES:] - self._passive_rest
        passive = params.passive_stiffness * np.maximum(passive_stretch, 0.0)
        return np.concatenate([actuated, passive])

    def cable_lengths(self) -> np.ndarray:
        """Current length ``[9]`` (m) of the 6 actuated cables then the 3 tendons."""
        end_caps = self.true_end_caps()
        first, second = self._cable_end_caps
        return np.linalg.norm(end_caps[first] - end_caps[second], axis=-1)

    def physics_state(self) -> np.ndarray:
        """MuJoCo's full physics state (time, positions, velocities, motor rest lengths)."""
        state = np.empty(mujoco.mj_stateSize(self.model, PHYSICS_STATE))
        mujoco.mj_getState(self.model, self.data, state, PHYSICS_STATE)
        return state

    def set_physics_state(self, state: np.ndarray) -> Observation:
        """Restore a state from ``physics_state`` and return the (new) observation."""
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=float), PHYSICS_STATE)
        mujoco.mj_forward(self.model, self.data)
        return self._observe()

    def lowest_penetration(self) -> float:
        """Deepest contact penetration right now (m, >= 0): how far geoms sink."""
        if self.data.ncon == 0:
            return 0.0
        return float(max(0.0, -np.min(self.data.contact.dist[: self.data.ncon])))


def resting_observations(
    course: Course, seed: int, face: int | None
) -> tuple[Observation, Observation]:
    """The first two observations of a robot at rest on ``face`` of ``course`` (after
    ``reset`` and after one period of zero commands): what a model needs to start from."""
    sim = TensegritySim(course, seed=seed, face=face)
    first = sim.reset()
    second = sim.step(np.zeros(NUM_ACTUATED_CABLES))
    return first, second
