"""The robot's resting poses, one per side face of the prism, found by settling in MuJoCo.

A side face is a triangle of the prism's convex hull made of end caps from both ends (two
from one end triangle, one from the other). Lying on one, the robot's principal axis is
close to horizontal and it rolls sideways along its heading. The two end triangles are
also hull faces, but the robot standing on an end is not a rolling pose and is excluded.

Each pose is stored in the robot frame: CoM at the origin of the xy-plane, heading along
+x, the contact face on the plane z = 0.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim.mjcf import build_mjcf, end_cap_site, rod_poses_from_end_caps

SETTLE_TIME = 3.0  # s, long enough for the design pose to come to rest on a floor


def _rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix that turns unit vector ``a`` onto unit vector ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    cross = np.cross(a, b)
    cosine = float(a @ b)
    if cosine < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    skew = np.array([[0, -cross[2], cross[1]], [cross[2], 0, -cross[0]], [-cross[1], cross[0], 0]])
    return np.eye(3) + skew + skew @ skew / (1.0 + cosine)


def to_robot_frame(end_caps: np.ndarray) -> np.ndarray:
    """End caps ``[6, 3]`` moved so the CoM is over the origin, heading +x, lowest z = 0."""
    com = geometry.robot_center_of_mass(end_caps)
    angle = float(geometry.heading_angle(end_caps))
    local = (end_caps - [com[0], com[1], 0.0]) @ geometry.rotation_about_z(-angle).T
    local[:, 2] -= local[:, 2].min()
    return local


@functools.lru_cache(maxsize=8)
def rest_poses(params: RobotParameters) -> tuple[tuple[tuple[int, int, int], np.ndarray], ...]:
    """``(face, end caps [6, 3])`` for every side face, settled on a flat floor.

    End caps are in the robot frame (``to_robot_frame``); their z is the height of each
    end cap's centre minus that of the lowest one.
    """
    model = mujoco.MjModel.from_xml_string(build_mjcf(params))
    data = mujoco.MjData(model)
    configure_damping(model, params)
    design = params.design_end_caps()
    site_ids = end_cap_site_ids(model)
    poses = []
    for face in params.side_faces():
        a, b, c = (design[i] for i in face)
        outward = np.cross(b - a, c - a)
        if outward @ (a - design.mean(axis=0)) < 0:
            outward = -outward
        rotated = design @ _rotation_taking(outward, np.array([0.0, 0.0, -1.0])).T
        rotated[:, 2] += params.end_cap_radius + 0.002 - rotated[:, 2].min()
        mujoco.mj_resetData(model, data)
        set_rod_poses(data, rotated)
        data.act[:] = params.initial_rest_lengths()
        mujoco.mj_step(model, data, nstep=round(SETTLE_TIME / params.physics_timestep))
        settled = data.site_xpos[site_ids].copy()
        poses.append((face, to_robot_frame(settled)))
    return tuple(poses)


def end_cap_site_ids(model: mujoco.MjModel) -> np.ndarray:
    """Site ids of the 6 end caps, in end-cap order."""
    return np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, end_cap_site(i)) for i in range(6)]
    )


def set_rod_poses(data: mujoco.MjData, end_caps: np.ndarray) -> None:
    """Place the three free rods so their end caps are at ``end_caps`` ``[6, 3]``; zero velocity."""
    positions, quaternions = rod_poses_from_end_caps(end_caps)
    for rod in range(3):
        data.qpos[7 * rod : 7 * rod + 3] = positions[rod]
        data.qpos[7 * rod + 3 : 7 * rod + 7] = quaternions[rod]
    data.qvel[:] = 0.0


def configure_damping(model: mujoco.MjModel, params: RobotParameters) -> None:
    """Linear and angular damping on each rod's free joint (MJCF has one value per joint)."""
    for rod in range(3):
        model.dof_damping[6 * rod : 6 * rod + 3] = params.linear_damping
        model.dof_damping[6 * rod + 3 : 6 * rod + 6] = params.angular_damping


def resting_dimensions(params: RobotParameters) -> tuple[float, float, float]:
    """The robot's outer size at rest (m): along its heading, along its axis, height.

    The largest over the resting faces, end-cap radius included.
    """
    extents = []
    for _, end_caps in rest_poses(params):
        extent = end_caps.max(axis=0) - end_caps.min(axis=0) + 2.0 * params.end_cap_radius
        extents.append(extent)
    along_heading, along_axis, height = np.max(extents, axis=0)
    return float(along_heading), float(along_axis), float(height)
