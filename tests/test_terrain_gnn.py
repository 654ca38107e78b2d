"""The GNN on rough terrain: the heightfield as the ground's contact surface (the tangent
plane under each robot node), batched, turned with the training augmentation, on the fast
path, and the planar-only baseline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import resting_model_state, run_cli

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.config import ModelConfig, TrainConfig
from tensegrity_mpc.model.environment import environment_tensors, stack_environments
from tensegrity_mpc.model.terrain_contact import TerrainTensors, sphere_terrain
from tensegrity_mpc.model.train import _rotation_matrices


@pytest.fixture(scope="module")
def model():
    loaded, _ = load_model(bundled_model_path())
    return loaded


def ground_distances(model, state, environment) -> torch.Tensor:
    """The contact edges' distance feature to the ground row, ``[B, 9]`` (m, clamped at
    the contact threshold)."""
    graph = model.graph(state, torch.zeros(state.end_caps.shape[0], model.horizon, 6), environment)
    return graph.contact_edges[:, :9, 0]


def test_the_model_sees_the_heightfield_and_the_planar_baseline_does_not(model):
    course = load_course("rough_hill")
    assert environment_tensors(course).terrain is not None
    assert ModelConfig(terrain_contact=False).environment(course).terrain is None
    assert TrainConfig(variant="planar_only").model.terrain_contact is False
    assert TrainConfig(variant="full").model.terrain_contact is True
    model = model.double()
    state = resting_model_state(model, course, 1, dtype=torch.float64)
    with torch.no_grad():
        terrain = ground_distances(
            model, state, environment_tensors(course).to("cpu", torch.float64)
        )
        planar = ground_distances(
            model,
            state,
            environment_tensors(course, terrain_contact=False).to("cpu", torch.float64),
        )
    # The end caps rest on the hill, 5-9 cm above z = 0: the terrain-aware ground is under
    # them (within a few millimetres), the plane z = 0 is not.
    caps = list((0, 2, 3, 5, 6, 8))
    resting = state.end_caps[0]
    # Vertical gaps: within a millimetre of the normal ones for gaps this small.
    field = course.heightfield()
    expected = (
        resting[:, 2].numpy()
        - field.height_at(resting[:, 0].numpy(), resting[:, 1].numpy())
        - model.params.end_cap_radius
    )
    assert np.allclose(terrain[0, caps].numpy(), np.minimum(expected, 0.05), atol=1e-3)
    assert float(terrain[0, caps].abs().min()) < 0.001, "some end caps touch the ground"
    assert float(planar[0, caps].min()) > 0.02
    model.float()


def test_a_level_terrain_gives_the_plane(model):
    """A level course's row in a mixed training batch: the plane's features, the end caps'
    to the bit, the rods' within float rounding (the capsule search's axis point)."""
    course = load_course("flat")
    state = resting_model_state(model, course, 3, shift=np.array([0.0, 0.0, 0.004]))
    state.velocities = torch.randn(3, 6, 3, generator=torch.Generator().manual_seed(0)) * 0.1
    plane = environment_tensors(course).to("cpu", torch.float32).expand(3)
    level = environment_tensors(course).to("cpu", torch.float32).expand(3)
    level.terrain = TerrainTensors.level()
    commands = torch.zeros(3, model.horizon, 6)
    with torch.no_grad():
        first, second = model.graph(state, commands, plane), model.graph(state, commands, level)
    caps = list((0, 2, 3, 5, 6, 8))
    assert torch.equal(first.contact_edges[:, caps], second.contact_edges[:, caps])
    assert torch.allclose(first.contact_edges, second.contact_edges, rtol=0, atol=1e-7)
    assert torch.allclose(first.robot_nodes, second.robot_nodes, rtol=0, atol=1e-7)


def test_mixed_batches_pad_the_heights_and_turn_with_the_augmentation(model):
    """A training batch: rough, rough_hill and flat ground together, each turned by its
    own angle; every sample's contact features are those of its course alone."""
    names = ["rough", "rough_hill", "flat"]
    courses = [load_course(name) for name in names]
    model = model.double()
    states = [resting_model_state(model, course, 1, dtype=torch.float64) for course in courses]
    singles = [environment_tensors(course).to("cpu", torch.float64) for course in courses]
    with torch.no_grad():
        alone = [
            model.graph(state, torch.zeros(1, model.horizon, 6), environment.expand(1))
            for state, environment in zip(states, singles, strict=True)
        ]
        batched_environment = stack_environments(singles)
        assert batched_environment.terrain.heights.shape[0] == 3
        rotation = torch.from_numpy(_rotation_matrices(np.array([0.7, -2.1, 3.0])))
        turned = batched_environment.rotated_about_z(rotation)
        state = states[0]
        caps = torch.cat([s.end_caps for s in states])
        velocities = torch.cat([s.velocities for s in states])
        state.end_caps = torch.einsum("bij,bnj->bni", rotation, caps)
        state.velocities = torch.einsum("bij,bnj->bni", rotation, velocities)
        state.rest_lengths = torch.cat([s.rest_lengths for s in states])
        state.command_history = torch.cat([s.command_history for s in states])
        together = model.graph(state, torch.zeros(3, model.horizon, 6), turned)
    for index, single in enumerate(alone):
        ground = together.contact_edges[index, :9]
        expected = single.contact_edges[0, :9]
        assert torch.allclose(ground[:, 0], expected[:, 0], atol=1e-9), names[index]
        turned_normals = expected[:, 1:4] @ rotation[index].T
        assert torch.allclose(ground[:, 1:4], turned_normals, atol=1e-9), names[index]
        assert torch.allclose(together.robot_nodes[index, :, 6:], single.robot_nodes[0, :, 6:])
    model.float()


@pytest.mark.parametrize("course_name", ["rough", "rough_hill"])
def test_the_fast_path_predicts_what_the_reference_path_does_on_terrain(model, course_name):
    course = load_course(course_name)
    samples = 4
    state = resting_model_state(model, course, samples)
    environment = environment_tensors(course).to("cpu", torch.float32).expand(samples)
    controls = torch.rand(samples, 60, 6, generator=torch.Generator().manual_seed(2)) * 2 - 1
    with torch.no_grad():
        reference = model.rollout(state, controls, environment, fast=False)
        fast = model.rollout(state, controls, environment, fast=True)
    assert float((reference.end_caps - fast.end_caps).abs().max()) <= 1e-5


def test_batched_terrain_lookup_matches_each_grid_alone():
    fields = [load_course(name).heightfield() for name in ("rough", "rough_hill")]
    alone = [TerrainTensors.from_heightfield(field, dtype=torch.float64) for field in fields]
    from tensegrity_mpc.model.environment import stack_terrains

    batched = stack_terrains(alone)
    rng = np.random.default_rng(3)
    centres = torch.from_numpy(rng.uniform([0.0, -0.8, 0.1], [4.0, 0.8, 0.4], (2, 5, 3)))
    radius = torch.full((2, 5), 0.02, dtype=torch.float64)
    together = sphere_terrain(centres, radius, batched)
    for index, terrain in enumerate(alone):
        single = sphere_terrain(centres[index], radius[index], terrain)
        # The same surface (a lone grid reads a table of each cell's coefficients, a
        # batch its corners): equal to float64 rounding.
        assert torch.allclose(together.distance[index], single.distance, rtol=0, atol=1e-12)
        assert torch.allclose(together.normal[index], single.normal, rtol=0, atol=1e-12)


def test_hybrid_navigates_rough_terrain_with_the_gnn(tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli(
        "navigate",
        "--course",
        "rough",
        "--controller",
        "hybrid",
        "--time-limit",
        "1",
        "--no-video",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "result.json").read_text())
    assert summary["course"] == "rough"


def test_evaluation_data_may_use_held_out_courses_and_is_never_trained_on(tmp_path: Path):
    data = tmp_path / "heldout"
    arguments = ["collect", "--courses", "rough", "--episodes", "1", "--duration", "0.5"]
    refused = run_cli(*arguments, "--out", str(data))
    assert refused.returncode == 2 and "kept out of training" in refused.stderr
    assert not data.exists()
    collected = run_cli(*arguments, "--evaluation", "--out", str(data))
    assert collected.returncode == 0, collected.stderr
    training = run_cli("train", str(data), "--steps", "1", "--out", str(tmp_path / "model"))
    assert training.returncode == 2 and "Traceback" not in training.stderr
    assert "kept out of training" in training.stderr
    assert len(training.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "model" / "latest.pt").exists()


def test_batched_turned_terrain_gradients_pass_gradcheck():
    """The training path (padded heights, each sample turned) is differentiable in the
    query points as the lone grid is."""
    from tensegrity_mpc.model.environment import stack_terrains

    fields = [load_course(name).heightfield() for name in ("rough", "rough_hill")]
    batched = stack_terrains(
        [TerrainTensors.from_heightfield(field, dtype=torch.float64) for field in fields]
    ).rotated_about_z(torch.from_numpy(_rotation_matrices(np.array([0.4, -1.2]))))
    # Points off the cells' edges in each terrain's own frame, turned into the world.
    r = fields[0].resolution
    local = torch.tensor(
        [[[1.0 + 0.31 * r, 0.2 + 0.37 * r, 0.06]], [[2.0 + 0.62 * r, -0.3 + 0.41 * r, 0.65]]],
        dtype=torch.float64,
    )
    world = (batched.rotation.unsqueeze(1) @ local.unsqueeze(-1)).squeeze(-1)
    world.requires_grad_(True)
    radius = torch.full((2, 1), 0.02, dtype=torch.float64)
    assert torch.autograd.gradcheck(
        lambda centre: sphere_terrain(centre, radius, batched).distance, (world,)
    )
