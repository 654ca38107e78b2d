"""MuJoCo's own contacts, for checking the learned model's contact geometry against them."""

from __future__ import annotations

import mujoco
import numpy as np

from tensegrity_mpc.courses import Course
from tensegrity_mpc.sim.mjcf import _terrain_xml


def sphere_terrain_contact(
    course: Course, center: np.ndarray, radius: float
) -> tuple[float, np.ndarray] | None:
    """MuJoCo's deepest contact of a free sphere (``center [3]``, ``radius``, m) with the
    terrain of ``course``: signed distance (m, negative when penetrating) and the unit
    normal pointing up out of the terrain; ``None`` when MuJoCo finds no contact."""
    asset, geom, _ = _terrain_xml(course)
    if not asset:
        raise ValueError(f"course {course.name} has no terrain")
    x, y, z = (float(v) for v in center)
    xml = (
        f"<mujoco><default><default class='environment'/></default><asset>{asset}</asset>"
        f'<worldbody>{geom}<body pos="{x} {y} {z}"><freejoint/>'
        f'<geom type="sphere" size="{radius}"/></body></worldbody></mujoco>'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if data.ncon == 0:
        return None
    contact = min((data.contact[i] for i in range(data.ncon)), key=lambda c: c.dist)
    normal = np.array(contact.frame[:3]) * np.sign(contact.frame[2])
    return float(contact.dist), normal
