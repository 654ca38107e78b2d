"""The paper's derived quantities, computed from end-cap positions.

All functions take end caps ``[..., 6, 3]`` (m; rows ``2i`` and ``2i+1`` are the left and
right ends of rod ``i``) with any leading batch dimensions, and work on NumPy arrays.

- rod principal axis: unit vector from a rod's left end to its right end;
- robot CoM: mean of the rod positions (each rod's mass is symmetric about its middle,
  so a rod's position is the midpoint of its end caps);
- robot principal axis: normalised mean of the rod principal axes;
- planar principal axis: its normalised projection on the xy-plane;
- heading: the planar principal axis turned 90 degrees counter-clockwise about +z (the
  robot rolls sideways, along its heading);
- SE(2) pose: (CoM x, CoM y, heading angle).
"""

from __future__ import annotations

import numpy as np

_EPSILON = 1e-12


def _normalize(vectors: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.maximum(norms, _EPSILON)


def rod_endpoints(end_caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right endpoints of each rod, each ``[..., 3, 3]`` (m)."""
    end_caps = np.asarray(end_caps, dtype=float)
    return end_caps[..., 0::2, :], end_caps[..., 1::2, :]


def rod_positions(end_caps: np.ndarray) -> np.ndarray:
    """Rod centres ``[..., 3, 3]`` (m)."""
    left, right = rod_endpoints(end_caps)
    return 0.5 * (left + right)


def rod_principal_axes(end_caps: np.ndarray) -> np.ndarray:
    """Unit rod axes from left to right endpoint ``[..., 3, 3]``."""
    left, right = rod_endpoints(end_caps)
    return _normalize(right - left)


def robot_center_of_mass(end_caps: np.ndarray) -> np.ndarray:
    """Mean of the rod positions ``[..., 3]`` (m)."""
    return rod_positions(end_caps).mean(axis=-2)


def robot_principal_axis(end_caps: np.ndarray) -> np.ndarray:
    """Normalised mean of the rod principal axes ``[..., 3]``."""
    return _normalize(rod_principal_axes(end_caps).mean(axis=-2))


def planar_principal_axis(end_caps: np.ndarray) -> np.ndarray:
    """Normalised xy-projection of the robot principal axis ``[..., 2]``."""
    return _normalize(robot_principal_axis(end_caps)[..., :2])


def heading_vector(end_caps: np.ndarray) -> np.ndarray:
    """Unit heading ``[..., 2]``: the planar principal axis turned +90 degrees about z."""
    axis = planar_principal_axis(end_caps)
    return np.stack([-axis[..., 1], axis[..., 0]], axis=-1)


def heading_angle(end_caps: np.ndarray) -> np.ndarray:
    """Heading angle ``[...]`` (rad, in (-pi, pi], from +x counter-clockwise)."""
    heading = heading_vector(end_caps)
    return np.arctan2(heading[..., 1], heading[..., 0])


def se2_pose(end_caps: np.ndarray) -> np.ndarray:
    """Planar pose ``[..., 3]``: CoM x (m), CoM y (m), heading angle (rad)."""
    com = robot_center_of_mass(end_caps)
    return np.concatenate([com[..., :2], heading_angle(end_caps)[..., None]], axis=-1)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def axis_turn(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """How far (rad, counter-clockwise positive) the rolling axis turned from end caps
    ``before`` to ``after`` ``[..., 6, 3]`` (m) -> ``[...]``: the axis is a line, so the turn
    is taken within (-pi/2, pi/2], whichever way the heading's sign came out."""
    return wrap_angle(2.0 * (heading_angle(after) - heading_angle(before))) / 2.0


def rotation_about_z(angle: float) -> np.ndarray:
    """Rotation matrix ``[3, 3]`` of ``angle`` rad about +z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
