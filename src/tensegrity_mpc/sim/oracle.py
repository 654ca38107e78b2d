"""The MuJoCo oracle: the true simulator as a batched dynamics, from full states.

``MujocoOracle`` implements the same ``rollout`` contract as the GNN (end caps
``[M, T, 6, 3]``, rest lengths ``[M, T, 6]``), with MuJoCo's multi-threaded ``rollout``
module. It needs the full MuJoCo state (``TensegritySim.physics_state()``), which the
real robot never has: it is an upper bound for comparisons, not a deployable model.
``OracleDynamics`` wraps it as ``BatchedDynamics`` over a running simulator: its belief
is that simulator's state.

``physics_state_from_observations`` builds the MuJoCo state that two observations alone
imply (what the GNN sees): the rods' poses from the end caps, their velocities by finite
differences, the motors' state from the encoders. MuJoCo from that state is the best any
model of the observations could do with perfect physics: a ceiling that separates what
the hidden state costs from what a model's errors cost.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from mujoco import rollout as mujoco_rollout

from tensegrity_mpc.courses import Course
from tensegrity_mpc.geometry import rod_positions, rod_principal_axes
from tensegrity_mpc.interfaces import Observation, ObservationHistory, Prediction
from tensegrity_mpc.robot import NUM_RODS, RobotParameters
from tensegrity_mpc.sim.mjcf import rod_poses_from_end_caps
from tensegrity_mpc.sim.simulator import PHYSICS_STATE, TensegritySim, end_caps_from_qpos

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


class MujocoOracle:
    """Rolls the simulator of ``course`` out from recorded physics states."""

    def __init__(
        self, course: Course, params: RobotParameters | None = None, threads: int = 2
    ) -> None:
        self.sim = TensegritySim(course, params=params, settle_time=0.0)
        self.params = self.sim.params
        self.model = self.sim.model
        self.threads = threads
        self._datas = [mujoco.MjData(self.model) for _ in range(threads)]
        nq, nv = self.model.nq, self.model.nv
        self._qpos = slice(1, 1 + nq)
        self._act = slice(1 + nq + nv, 1 + nq + nv + self.model.na)
        # MuJoCo writes the state after every physics step: [M, T * substeps, S] doubles
        # (47 MB for 128 x 2 s). Reused from call to call: allocating it anew cost 17 % of
        # a rollout in page faults (measured, 948 -> 784 ms).
        self._output: np.ndarray | None = None

    def full_states(self, physics_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Our recorded states ``[M, S]`` -> MuJoCo full-physics states and warm starts."""
        data = self.sim.data
        full, warm = [], []
        for state in np.atleast_2d(physics_states):
            mujoco.mj_setState(self.model, data, state, PHYSICS_STATE)
            vector = np.empty(mujoco.mj_stateSize(self.model, FULL))
            mujoco.mj_getState(self.model, data, vector, FULL)
            full.append(vector)
            warm.append(data.qacc_warmstart.copy())
        return np.array(full), np.array(warm)

    def rollout(
        self, physics_states: np.ndarray, controls: np.ndarray | torch.Tensor
    ) -> Prediction:
        """``physics_states`` ``[M, S]`` (or ``[S]``), ``controls`` ``[M, T, 6]`` in [-1, 1]."""
        controls = np.asarray(controls.cpu() if isinstance(controls, torch.Tensor) else controls)
        batch, steps, _ = controls.shape
        states = np.atleast_2d(physics_states)
        # One start for every sample (MPPI's case): converted once, then repeated.
        initial, warm = self.full_states(states)
        if initial.shape[0] == 1 and batch > 1:
            initial, warm = np.repeat(initial, batch, axis=0), np.repeat(warm, batch, axis=0)
        substeps = self.params.substeps
        ctrl = -np.clip(controls, -1.0, 1.0) * self.params.max_cable_speed
        ctrl = np.repeat(ctrl.astype(float), substeps, axis=1)  # one row per physics step
        shape = (batch, steps * substeps, initial.shape[1])
        if self._output is None or self._output.shape != shape:
            self._output = np.empty(shape)
        output, _ = mujoco_rollout.rollout(
            self.model,
            self._datas,
            initial,
            ctrl,
            initial_warmstart=warm,
            state=self._output,
            persistent_pool=False,
        )
        sampled = output[:, substeps - 1 :: substeps]  # the state after each control period
        qpos = sampled[..., self._qpos].reshape(batch, steps, NUM_RODS, 7)
        end_caps = end_caps_from_qpos(qpos, self.params.rod_length)
        rest = sampled[..., self._act].copy()  # not a view of the reused buffer
        return Prediction(end_caps=torch.from_numpy(end_caps), rest_lengths=torch.from_numpy(rest))


def physics_state_from_observations(
    model: mujoco.MjModel, previous: Observation, latest: Observation
) -> np.ndarray:
    """The physics state ``[S]`` (``PHYSICS_STATE`` layout) that two observations imply.

    Rod centres and axes from ``latest``'s end caps ``[6, 3]`` (m); linear velocities
    (m/s) and the angular velocities across each rod's axis (rad/s) by finite differences
    over ``latest.time - previous.time`` (zero when the two coincide, as after a reset);
    the spin about a rod's own axis, which no end cap shows, zero (the rods' geoms and
    cable attachments lie on their axes; what leaving it out costs a planner's ranking is
    measured in docs/results/planning/README.md); the motors' rest lengths (m) from the
    encoders; no solver warm start. Its time is ``latest.time``.
    """
    data = mujoco.MjData(model)
    caps_now = np.asarray(latest.end_caps, dtype=float)
    caps_before = np.asarray(previous.end_caps, dtype=float)
    centres, quaternions = rod_poses_from_end_caps(caps_now)
    interval = float(latest.time - previous.time)
    qpos = data.qpos.reshape(NUM_RODS, 7)
    qvel = data.qvel.reshape(NUM_RODS, 6)
    qpos[:, :3], qpos[:, 3:] = centres, quaternions
    if interval > 0:
        qvel[:, :3] = (centres - rod_positions(caps_before)) / interval
        axis_before, axis_now = rod_principal_axes(caps_before), rod_principal_axes(caps_now)
        # The rotation carrying one axis into the other, as a rate (world frame)...
        cross = np.cross(axis_before, axis_now)
        sine = np.linalg.norm(cross, axis=1, keepdims=True)
        angle = np.arctan2(sine, np.sum(axis_before * axis_now, axis=1, keepdims=True))
        scale = np.divide(angle, sine, out=np.ones_like(sine), where=sine > 1e-12)
        angular_world = cross * scale / interval
        # ... and in the rod's own frame, as MuJoCo's free joints keep it.
        for rod in range(NUM_RODS):
            inverse = np.empty(4)
            mujoco.mju_negQuat(inverse, quaternions[rod])
            mujoco.mju_rotVecQuat(qvel[rod, 3:], angular_world[rod], inverse)
    data.act[:] = np.asarray(latest.rest_lengths, dtype=float)
    data.time = float(latest.time)
    state = np.empty(mujoco.mj_stateSize(model, PHYSICS_STATE))
    mujoco.mj_getState(model, data, state, PHYSICS_STATE)
    return state


class OracleDynamics:
    """MuJoCo as ``BatchedDynamics`` for a controller of ``sim``: the belief is ``sim``'s
    full physics state (the history of observations is not needed), the rollouts run on
    ``threads`` MuJoCo threads."""

    command_history = 0

    def __init__(self, sim: TensegritySim, threads: int = 2) -> None:
        self.sim = sim
        self.oracle = MujocoOracle(sim.course, threads=threads)
        self.control_period = sim.params.control_period

    def belief(self, history: ObservationHistory) -> np.ndarray:
        """``sim``'s physics state ``[S]`` now."""
        return self.sim.physics_state()

    def rollout(self, belief: np.ndarray, controls: torch.Tensor) -> Prediction:
        return self.oracle.rollout(belief, controls)
