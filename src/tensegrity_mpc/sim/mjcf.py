"""Generate the MuJoCo model (MJCF text) of the robot on a course, from the parameters.

Never edit the generated XML by hand: change ``RobotParameters`` or the course instead.

Modelling choices (why):

- Each rod is one free body: a colliding capsule, two colliding end-cap spheres, and two
  non-colliding motor housings that carry mass (the real robot's motors sit on the rods).
- Actuated cables are spatial tendons driven by ``general`` actuators with an integrator:
  the control is the reel rate (m/s) and the actuator's activation is the cable's rest
  length, so the motor state is part of MuJoCo's state. Force is ``-k (length - rest)``,
  clamped to ``[-max_force, 0]``: a cable pulls, and is exactly zero while slack.
- Passive tendons are pure springs with a dead band (``springlength="0 L0"``): zero force
  below their rest length.
- Cables carry no damping (it would act while slack); energy leaves through a small
  linear and angular damping on each rod's free joint and through contacts.
"""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.courses.schema import Box, Course
from tensegrity_mpc.robot import (
    ACTUATED_CABLE_END_CAPS,
    NUM_RODS,
    PASSIVE_TENDON_END_CAPS,
    RobotParameters,
)

ROD_COLORS = ("0.85 0.2 0.2 1", "0.2 0.45 0.85 1", "0.95 0.75 0.1 1")
BOX_COLORS = {
    "wall": "0.55 0.45 0.4 1",
    "ramp": "0.45 0.55 0.45 1",
    "ceiling": "0.5 0.4 0.6 0.8",
    "floor": "0.5 0.5 0.5 1",
}
GOAL_MARKER_RADIUS = 0.06  # m, the green sphere drawn at the goal
TERRAIN_BASE = 0.1  # m of solid MuJoCo puts under a heightfield's lowest sample
TERRAIN_COLOR = "0.62 0.58 0.5 1"


def end_cap_site(index: int) -> str:
    """Name of the site at the centre of end cap ``index``."""
    return f"end_cap_{index}"


def rod_body(rod: int) -> str:
    return f"rod_{rod}"


def quaternion_from_z_to(direction: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating +z onto ``direction``."""
    direction = direction / np.linalg.norm(direction)
    z = np.array([0.0, 0.0, 1.0])
    cross = np.cross(z, direction)
    dot = float(np.dot(z, direction))
    if dot < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    quaternion = np.array([1.0 + dot, *cross])
    return quaternion / np.linalg.norm(quaternion)


def rod_poses_from_end_caps(end_caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rod centres ``[3, 3]`` (m) and quaternions ``[3, 4]`` from end caps ``[6, 3]``."""
    positions = np.zeros((NUM_RODS, 3))
    quaternions = np.zeros((NUM_RODS, 4))
    for rod in range(NUM_RODS):
        left, right = end_caps[2 * rod], end_caps[2 * rod + 1]
        positions[rod] = 0.5 * (left + right)
        quaternions[rod] = quaternion_from_z_to(right - left)
    return positions, quaternions


def _numbers(values: np.ndarray | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _box_xml(box: Box) -> str:
    return (
        f'<geom name="box_{box.name}" type="box" pos="{_numbers(box.center)}" '
        f'size="{_numbers(box.half_size)}" euler="{_numbers(box.euler)}" '
        f'rgba="{BOX_COLORS[box.kind]}" class="environment"/>'
    )


def _terrain_xml(course: Course) -> tuple[str, str, float]:
    """The course's heightfield as an MJCF asset and geom, and the height (m) to put the
    floor plane at (below the terrain, so that only the terrain is touched); no terrain:
    two empty strings and 0."""
    field = course.heightfield()
    if field is None:
        return "", "", 0.0
    xmin, xmax, ymin, ymax = field.extent
    low, high = float(field.heights.min()), float(field.heights.max())
    rows, columns = field.shape
    span = max(high - low, 1e-6)  # MuJoCo rescales the samples to [0, span]
    # MuJoCo reads ``elevation`` as an image: its first row is the grid's last (+y).
    elevation = _numbers((field.heights[::-1] - low).ravel())
    asset = (
        f'<hfield name="terrain" nrow="{rows}" ncol="{columns}" '
        f'size="{(xmax - xmin) / 2:.9g} {(ymax - ymin) / 2:.9g} {span:.9g} {TERRAIN_BASE:.9g}" '
        f'elevation="{elevation}"/>'
    )
    geom = (
        f'<geom name="terrain" type="hfield" hfield="terrain" '
        f'pos="{(xmin + xmax) / 2:.9g} {(ymin + ymax) / 2:.9g} {low:.9g}" '
        f'rgba="{TERRAIN_COLOR}" class="environment"/>'
    )
    return asset, geom, low - TERRAIN_BASE - 0.01


def build_mjcf(params: RobotParameters, course: Course | None = None) -> str:
    """MJCF text of the robot (in its design pose at the origin) on ``course``.

    Without a course, the robot stands on an open floor.
    """
    half = params.rod_length / 2.0
    positions, quaternions = rod_poses_from_end_caps(params.design_end_caps())
    if course is not None:
        xmin, xmax, ymin, ymax = course.bounds
    else:
        xmin, xmax, ymin, ymax = -2.0, 2.0, -2.0, 2.0
    floor_center = ((xmin + xmax) / 2, (ymin + ymax) / 2)
    floor_half = ((xmax - xmin) / 2 + 1.0, (ymax - ymin) / 2 + 1.0)
    terrain_asset, terrain_geom, floor_z = ("", "", 0.0) if course is None else _terrain_xml(course)

    rods = []
    for rod in range(NUM_RODS):
        color = ROD_COLORS[rod]
        rods.append(
            f"""
    <body name="{rod_body(rod)}" pos="{_numbers(positions[rod])}"
          quat="{_numbers(quaternions[rod])}">
      <freejoint name="rod_{rod}_joint"/>
      <geom name="rod_{rod}_tube" type="capsule" fromto="0 0 {-half:.9g} 0 0 {half:.9g}"
            size="{params.rod_radius:.9g}" mass="{params.rod_tube_mass:.9g}" rgba="{color}"
            class="robot"/>
      <geom name="rod_{rod}_cap_left" type="sphere" pos="0 0 {-half:.9g}"
            size="{params.end_cap_radius:.9g}" mass="{params.end_cap_mass:.9g}" rgba="{color}"
            class="robot"/>
      <geom name="rod_{rod}_cap_right" type="sphere" pos="0 0 {half:.9g}"
            size="{params.end_cap_radius:.9g}" mass="{params.end_cap_mass:.9g}" rgba="{color}"
            class="robot"/>
      <geom name="rod_{rod}_motor_left" type="cylinder" pos="0 0 {-params.motor_offset:.9g}"
            size="{params.motor_radius:.9g} 0.03" mass="{params.motor_mass:.9g}"
            rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0" group="1"/>
      <geom name="rod_{rod}_motor_right" type="cylinder" pos="0 0 {params.motor_offset:.9g}"
            size="{params.motor_radius:.9g} 0.03" mass="{params.motor_mass:.9g}"
            rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0" group="1"/>
      <site name="{end_cap_site(2 * rod)}" pos="0 0 {-half:.9g}" size="0.005"/>
      <site name="{end_cap_site(2 * rod + 1)}" pos="0 0 {half:.9g}" size="0.005"/>
    </body>"""
        )

    tendons = []
    actuators = []
    stiffness = params.actuated_stiffness
    for index, (a, b) in enumerate(ACTUATED_CABLE_END_CAPS):
        tendons.append(
            f"""
    <spatial name="cable_{index}" width="0.003" rgba="0.9 0.3 0.1 1">
      <site site="{end_cap_site(a)}"/><site site="{end_cap_site(b)}"/>
    </spatial>"""
        )
        actuators.append(
            f"""
    <general name="motor_{index}" tendon="cable_{index}" dyntype="integrator"
             gaintype="fixed" gainprm="{stiffness:.9g}"
             biastype="affine" biasprm="0 {-stiffness:.9g} 0"
             ctrllimited="true"
             ctrlrange="{-params.max_cable_speed:.9g} {params.max_cable_speed:.9g}"
             actlimited="true" actrange="{params.min_rest_length:.9g} {params.max_rest_length:.9g}"
             forcelimited="true" forcerange="{-params.max_cable_force:.9g} 0"/>"""
        )
    for index, ((a, b), rest) in enumerate(
        zip(PASSIVE_TENDON_END_CAPS, params.passive_rest_lengths(), strict=True)
    ):
        tendons.append(
            f"""
    <spatial name="tendon_{index}" width="0.002" rgba="0.2 0.7 0.9 1"
             stiffness="{params.passive_stiffness:.9g}" springlength="0 {rest:.9g}">
      <site site="{end_cap_site(a)}"/><site site="{end_cap_site(b)}"/>
    </spatial>"""
        )

    boxes = [] if course is None else [_box_xml(box) for box in course.boxes]
    goal = ""
    if course is not None:
        goal = f"""
    <site name="goal" type="sphere" size="{GOAL_MARKER_RADIUS}"
          pos="{course.goal.x:.9g} {course.goal.y:.9g} {GOAL_MARKER_RADIUS}"
          rgba="0.1 0.85 0.2 0.9"/>
    <site name="goal_region" type="cylinder" size="{course.goal.radius:.9g} 0.002"
          pos="{course.goal.x:.9g} {course.goal.y:.9g} 0.002" rgba="0.1 0.85 0.2 0.25"/>"""
    name = "tensegrity" if course is None else f"tensegrity_{course.name}"
    return f"""<mujoco model="{name}">
  <compiler angle="degree" autolimits="true" inertiafromgeom="true"/>
  <option timestep="{params.physics_timestep:.9g}" integrator="implicitfast" cone="elliptic"
          solver="Newton" iterations="50" ls_iterations="20"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="50"/>
  </visual>
  <default>
    <joint damping="0"/>
    <geom friction="{params.friction:.9g} 0.005 0.0001" condim="3"
          solref="{-params.contact_stiffness:.9g} {-params.contact_damping:.9g}"/>
    <default class="robot"/>
    <default class="environment"><geom contype="1" conaffinity="1"/></default>
  </default>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.72 0.72 0.7"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    {terrain_asset}
  </asset>
  <worldbody>
    <light pos="1 -1 6" dir="-0.15 0.15 -1" directional="true" diffuse="0.5 0.5 0.5"
           castshadow="true"/>
    <geom name="floor" type="plane" pos="{floor_center[0]:.9g} {floor_center[1]:.9g} {floor_z:.9g}"
          size="{floor_half[0]:.9g} {floor_half[1]:.9g} 0.05" material="grid" class="environment"/>
    {terrain_geom}{"".join(boxes)}{goal}{"".join(rods)}
  </worldbody>
  <tendon>{"".join(tendons)}
  </tendon>
  <actuator>{"".join(actuators)}
  </actuator>
</mujoco>
"""
