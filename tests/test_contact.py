"""Differentiable contact detection against MuJoCo, brute force and gradcheck."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from tensegrity_mpc.model.contact import (
    capsule_box,
    capsule_capsule,
    capsule_plane,
    sphere_box,
    sphere_plane,
)

SCENE = """<mujoco><worldbody>
<body mocap="true"><geom type="sphere" size="0.03"/></body>
<body mocap="true"><geom type="box" size="0.1 0.2 0.05"/></body>
<body mocap="true"><geom type="capsule" size="0.01 0.15"/></body>
<body mocap="true"><geom type="capsule" size="0.02 0.1"/></body>
</worldbody></mujoco>"""
HALF = np.array([0.1, 0.2, 0.05])


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64)


def _random_quaternion(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _matrix(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)


@pytest.fixture(scope="module")
def random_scenes():
    """Two thousand random poses and MuJoCo's own distances for them."""
    model = mujoco.MjModel.from_xml_string(SCENE)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    scenes = []
    for _ in range(2000):
        poses = [(rng.uniform(-0.2, 0.2, 3), _random_quaternion(rng)) for _ in range(4)]
        poses[1] = (rng.uniform(-0.05, 0.05, 3), poses[1][1])
        for body, (position, quaternion) in enumerate(poses):
            data.mocap_pos[body], data.mocap_quat[body] = position, quaternion
        mujoco.mj_forward(model, data)
        fromto = np.zeros(6)
        sphere_box_distance = mujoco.mj_geomDistance(model, data, 0, 1, 10.0, fromto)
        capsules_distance = mujoco.mj_geomDistance(model, data, 2, 3, 10.0, fromto)
        scenes.append((poses, sphere_box_distance, capsules_distance))
    return scenes


def _segment(position, quaternion, half_length):
    axis = _matrix(quaternion)[:, 2]
    return position - half_length * axis, position + half_length * axis


def test_sphere_box_agrees_with_mujoco(random_scenes):
    mine = []
    theirs = []
    for poses, expected, _ in random_scenes:
        (sphere, _), (box, box_quaternion) = poses[0], poses[1]
        found = sphere_box(_t(sphere), _t(0.03), _t(box), _t(_matrix(box_quaternion)), _t(HALF))
        mine.append(found.distance.item())
        theirs.append(expected)
    mine, theirs = np.array(mine), np.array(theirs)
    assert (theirs < 0).sum() > 200, "penetrating configurations are included"
    assert np.abs(mine - theirs).max() < 1e-5


def test_capsule_capsule_agrees_with_mujoco(random_scenes):
    errors, penetrating = [], 0
    for poses, _, expected in random_scenes:
        a0, a1 = _segment(*poses[2], 0.15)
        b0, b1 = _segment(*poses[3], 0.1)
        found = capsule_capsule(_t(a0), _t(a1), _t(0.01), _t(b0), _t(b1), _t(0.02))
        errors.append(abs(found.distance.item() - expected))
        penetrating += expected < 0
    assert penetrating > 50
    assert max(errors) < 1e-5


def test_batched_calls_equal_single_calls(random_scenes):
    spheres = np.array([poses[0][0] for poses, _, _ in random_scenes[:50]])
    boxes = np.array([poses[1][0] for poses, _, _ in random_scenes[:50]])
    rotations = np.array([_matrix(poses[1][1]) for poses, _, _ in random_scenes[:50]])
    batched = sphere_box(_t(spheres), _t(np.full(50, 0.03)), _t(boxes), _t(rotations), _t(HALF))
    for i in range(50):
        single = sphere_box(_t(spheres[i]), _t(0.03), _t(boxes[i]), _t(rotations[i]), _t(HALF))
        assert torch.allclose(batched.distance[i], single.distance)
        assert torch.allclose(batched.normal[i], single.normal)


def test_results_are_consistent_closest_points_and_unit_normals():
    rng = np.random.default_rng(1)
    for _ in range(200):
        center, rotation = rng.uniform(-0.2, 0.2, 3), _matrix(_random_quaternion(rng))
        found = sphere_box(_t(center), _t(0.03), _t(np.zeros(3)), _t(rotation), _t(HALF))
        assert torch.isclose(found.normal.norm(), torch.tensor(1.0, dtype=torch.float64))
        gap = ((found.point_a - found.point_b) * found.normal).sum()
        assert torch.isclose(gap, found.distance, atol=1e-9)


def test_capsule_box_matches_a_brute_force_search():
    rng = np.random.default_rng(2)
    samples = torch.linspace(0, 1, 4001, dtype=torch.float64)[:, None]
    for _ in range(100):
        a0, a1 = _t(rng.uniform(-0.3, 0.3, 3)), _t(rng.uniform(-0.3, 0.3, 3))
        rotation = _t(_matrix(_random_quaternion(rng)))
        found = capsule_box(a0, a1, _t(0.01), _t(np.zeros(3)), rotation, _t(HALF))
        points = a0 + samples * (a1 - a0)
        brute = sphere_box(points, _t(0.01), _t(np.zeros(3)), rotation, _t(HALF)).distance.min()
        assert abs(found.distance.item() - brute.item()) < 2e-4


def test_plane_contacts():
    up = _t([0, 0, 1])
    found = sphere_plane(_t([0.3, 0.1, 0.05]), _t(0.02), up, _t(0.0))
    assert found.distance.item() == pytest.approx(0.03)
    capsule = capsule_plane(_t([0, 0, 0.1]), _t([0.3, 0, 0.01]), _t(0.02), up, _t(0.0))
    assert capsule.distance.item() == pytest.approx(-0.01)
    np.testing.assert_allclose(capsule.point_b.numpy(), [0.3, 0, 0.0])


def _gradcheck(function, *inputs):
    tensors = [x.clone().requires_grad_(True) for x in inputs]
    assert torch.autograd.gradcheck(lambda *xs: function(*xs).distance, tensors)
    assert torch.autograd.gradcheck(lambda *xs: function(*xs).normal, tensors)


def test_gradcheck_sphere_box_outside_and_inside():
    rotation = _t(_matrix(np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])))

    def function(center, box_center, half):
        return sphere_box(center, _t(0.03), box_center, rotation, half)

    # (The exact centre is a kink of the distance: its gradient is checked for finiteness
    # in test_gradients_are_finite_in_degenerate_cases.)
    for center in ([0.3, 0.2, 0.1], [0.05, -0.03, 0.01], [0.02, 0.25, -0.01]):
        _gradcheck(function, _t(center), _t([0.0, 0.0, 0.0]), _t(HALF))


def test_gradcheck_capsules_generic_and_parallel():
    _gradcheck(
        lambda a0, a1, b0, b1: capsule_capsule(a0, a1, _t(0.01), b0, b1, _t(0.02)),
        _t([0, 0, 0]),
        _t([0.3, 0.05, 0]),
        _t([0.1, -0.2, 0.1]),
        _t([0.15, 0.2, 0.12]),
    )
    _gradcheck(  # parallel rods, side by side
        lambda a0, a1, b0, b1: capsule_capsule(a0, a1, _t(0.01), b0, b1, _t(0.02)),
        _t([0, 0, 0]),
        _t([0.3, 0, 0]),
        _t([0.1, 0.1, 0]),
        _t([0.4, 0.1, 0]),
    )


def test_gradients_are_finite_in_degenerate_cases():
    cases = [
        # Crossing segments (zero gap between axes), identical segments, a centre on a face.
        lambda a: capsule_capsule(
            a, _t([0.3, 0, 0]), _t(0.01), _t([0.15, -0.1, 0]), _t([0.15, 0.1, 0]), _t(0.01)
        ),
        lambda a: capsule_capsule(
            a, _t([0.3, 0, 0]), _t(0.01), _t([0, 0, 0]), _t([0.3, 0, 0]), _t(0.01)
        ),
        lambda a: sphere_box(a + _t([0.1, 0, 0]), _t(0.01), _t([0, 0, 0]), _t(np.eye(3)), _t(HALF)),
        lambda a: sphere_box(a, _t(0.01), _t([0, 0, 0]), _t(np.eye(3)), _t(HALF)),
        lambda a: capsule_box(a, _t([0.3, 0, 0]), _t(0.01), _t([0, 0, 0]), _t(np.eye(3)), _t(HALF)),
    ]
    for case in cases:
        a = _t([0.0, 0.0, 0.0]).requires_grad_(True)
        found = case(a)
        (found.distance.sum() + found.normal.sum() + found.point_a.sum()).backward()
        assert torch.all(torch.isfinite(a.grad))
