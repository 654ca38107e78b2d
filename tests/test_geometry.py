"""The paper's derived quantities against values computed by hand."""

from __future__ import annotations

import numpy as np

from tensegrity_mpc import geometry

# Three rods, all pointing along +y (left to right), at known places.
END_CAPS = np.array(
    [
        [0.0, 0.0, 0.0],  # rod 0 left
        [0.0, 2.0, 0.0],  # rod 0 right
        [1.0, 0.0, 1.0],  # rod 1 left
        [1.0, 2.0, 1.0],  # rod 1 right
        [2.0, 0.0, 0.0],  # rod 2 left
        [2.0, 2.0, 2.0],  # rod 2 right: tilted up by 45 degrees
    ]
)


def test_rod_positions_and_center_of_mass():
    np.testing.assert_allclose(geometry.rod_positions(END_CAPS), [[0, 1, 0], [1, 1, 1], [2, 1, 1]])
    np.testing.assert_allclose(geometry.robot_center_of_mass(END_CAPS), [1.0, 1.0, 2.0 / 3.0])


def test_principal_axes():
    s = 1.0 / np.sqrt(2.0)
    np.testing.assert_allclose(
        geometry.rod_principal_axes(END_CAPS), [[0, 1, 0], [0, 1, 0], [0, s, s]]
    )
    mean = np.array([0.0, 2.0 + s, s]) / 3.0
    np.testing.assert_allclose(geometry.robot_principal_axis(END_CAPS), mean / np.linalg.norm(mean))
    np.testing.assert_allclose(geometry.planar_principal_axis(END_CAPS), [0.0, 1.0])


def test_heading_is_axis_turned_ninety_degrees_counter_clockwise():
    # Planar axis +y, so the heading is -x.
    np.testing.assert_allclose(geometry.heading_vector(END_CAPS), [-1.0, 0.0], atol=1e-12)
    assert np.isclose(geometry.heading_angle(END_CAPS), np.pi)
    np.testing.assert_allclose(geometry.se2_pose(END_CAPS), [1.0, 1.0, np.pi])


def test_batched_inputs_keep_leading_dimensions():
    rotation = geometry.rotation_about_z(np.pi / 2)
    batch = np.stack([END_CAPS, END_CAPS @ rotation.T])
    poses = geometry.se2_pose(batch)
    assert poses.shape == (2, 3)
    # Turning the robot by +90 degrees about z turns the heading from pi to -pi/2.
    np.testing.assert_allclose(poses[1], [-1.0, 1.0, -np.pi / 2], atol=1e-12)


def test_axis_turn_ignores_which_way_the_heading_points():
    turned = END_CAPS @ geometry.rotation_about_z(0.3).T
    assert np.isclose(geometry.axis_turn(END_CAPS, turned), 0.3)
    assert np.isclose(geometry.axis_turn(turned, END_CAPS), -0.3)
    # A half-turn leaves the axis where it was.
    half = END_CAPS @ geometry.rotation_about_z(np.pi + 0.2).T
    assert np.isclose(geometry.axis_turn(END_CAPS, half), 0.2)


def test_wrap_angle():
    np.testing.assert_allclose(
        geometry.wrap_angle([3 * np.pi, -3 * np.pi / 2, 0.1]), [np.pi, np.pi / 2, 0.1]
    )
