"""The GNN's fast rollout path against its reference path, and the oracle's reused buffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import resting_model_state

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.environment import environment_tensors, stack_environments
from tensegrity_mpc.sim import resting_observations

TOLERANCE = 1e-5  # m, the largest end-cap difference the fast path may have


@pytest.fixture(scope="module")
def model():
    loaded, _ = load_model(bundled_model_path())
    return loaded


def next_to_a_box(course, kind: str) -> np.ndarray:
    """A shift that puts the resting robot against the first box of ``kind`` (a wall's
    side, or under a ceiling): its contact edges with the box are live."""
    box = next(b for b in course.boxes if b.kind == kind)
    first, _ = resting_observations(course, 0, 0)
    com = first.end_caps.mean(axis=0)
    if kind == "ceiling":  # under its middle
        return np.array([box.center[0] - com[0], box.center[1] - com[1], 0.0])
    # Beside the wall: the nearest end cap a few millimetres from its face along x.
    nearest = first.end_caps[:, 0].max()
    face = box.center[0] - box.half_size[0]
    return np.array([face - nearest - 0.02, box.center[1] - com[1], 0.0])


@pytest.mark.parametrize(
    ("course_name", "kind"), [("flat_obstacles", "wall"), ("low_clearance", "ceiling")]
)
def test_the_fast_path_predicts_what_the_reference_path_does(model, course_name, kind):
    course = load_course(course_name)
    samples = 6
    state = resting_model_state(model, course, samples, next_to_a_box(course, kind))
    environment = environment_tensors(course).to("cpu", torch.float32).expand(samples)
    live = model.prepare_live(environment)
    assert live is not None, "one course for every sample: the fast path applies"
    with torch.no_grad():
        graph = model.step_live(state, torch.zeros(samples, model.horizon, 6), live)
    controls = torch.rand(samples, 60, 6, generator=torch.Generator().manual_seed(1)) * 2 - 1
    with torch.no_grad():
        reference = model.rollout(state, controls, environment, fast=False)
        fast = model.rollout(state, controls, environment, fast=True)
    assert graph.end_caps.shape == (samples, model.horizon, 6, 3)
    assert float((reference.end_caps - fast.end_caps).abs().max()) <= TOLERANCE
    assert float((reference.rest_lengths - fast.rest_lengths).abs().max()) <= TOLERANCE


def test_the_live_graph_keeps_exactly_the_live_contact_edges(model):
    from tensegrity_mpc.model.graph import build_live_graph

    course = load_course("flat_obstacles")
    samples = 4
    state = resting_model_state(model, course, samples, next_to_a_box(course, "wall"))
    environment = environment_tensors(course).to("cpu", torch.float32).expand(samples)
    commands = torch.zeros(samples, model.horizon, 6)
    dense = model.graph(state, commands, environment)
    live = build_live_graph(
        state,
        commands,
        model.prepare_live(environment).surfaces,
        model.settings,
        model.params.rod_radius,
        model.params.end_cap_radius,
        model.passive_rest_lengths,
        model.stiffness,
    )
    sample, edge = dense.contact_mask.nonzero(as_tuple=True)
    assert len(sample) > 0 and bool((live.contact_surface > 0).any()), "a wall contact is live"
    assert torch.equal(live.contact_sample, sample)
    assert torch.equal(live.contact_surface * 9 + live.contact_node, edge)
    assert torch.equal(live.contact_edges, dense.contact_edges[sample, edge])
    assert torch.equal(live.robot_nodes, dense.robot_nodes)
    assert torch.equal(live.cable_edges, dense.cable_edges)


def assert_fast_rollout_is_the_reference(model, state, environment, seed: int) -> None:
    """Random controls over 0.4 s (two model calls): fast and reference end caps agree."""
    samples = state.end_caps.shape[0]
    generator = torch.Generator().manual_seed(seed)
    controls = torch.rand(samples, 40, 6, generator=generator) * 2 - 1
    with torch.no_grad():
        reference = model.rollout(state, controls, environment, fast=False)
        fast = model.rollout(state, controls, environment, fast=True)
    assert float((reference.end_caps - fast.end_caps).abs().max()) <= TOLERANCE


def surfaces_reordered(environment, order: list[int]):
    """The same surfaces in another row order (``order`` lists the old rows)."""
    from tensegrity_mpc.model.environment import EnvironmentTensors

    index = torch.tensor(order)
    return EnvironmentTensors(
        kinds=environment.kinds[:, index],
        centers=environment.centers[:, index],
        rotations=environment.rotations[:, index],
        half_sizes=environment.half_sizes[:, index],
        mask=environment.mask[:, index],
    )


def test_surfaces_in_any_row_order_get_the_reference_paths_features(model):
    """The fast path groups plane and box rows; with the ground after the boxes it must put
    the columns back in the rows' order (the features, bit for bit, and the rollout)."""
    from tensegrity_mpc.model.graph import build_live_graph

    course = load_course("low_clearance")
    samples = 4
    state = resting_model_state(model, course, samples, next_to_a_box(course, "ceiling"))
    environment = environment_tensors(course).to("cpu", torch.float32).expand(samples)
    count = environment.count
    environment = surfaces_reordered(environment, [*range(1, count), 0])  # ground last
    prepared = model.prepare_live(environment)
    assert prepared.surfaces.column_order is not None, "the reordering path is taken"
    commands = torch.zeros(samples, model.horizon, 6)
    dense = model.graph(state, commands, environment)
    live = build_live_graph(state, commands, prepared.surfaces, **model.graph_constants())
    sample, edge = dense.contact_mask.nonzero(as_tuple=True)
    assert bool((live.contact_surface == count - 1).any()), "ground contacts, now the last row"
    assert bool((live.contact_surface < count - 1).any()), "and ceiling contacts"
    assert torch.equal(live.contact_surface * 9 + live.contact_node, edge)
    assert torch.equal(live.contact_edges, dense.contact_edges[sample, edge])
    assert torch.equal(live.robot_nodes, dense.robot_nodes)
    assert_fast_rollout_is_the_reference(model, state, environment, seed=2)


def test_a_robot_in_the_air_has_no_live_contact_edges_and_the_same_prediction(model):
    """No live contact edge at all (the sparse buffers are empty): still the reference's."""
    from tensegrity_mpc.model.graph import build_live_graph

    course = load_course("flat")
    samples = 3
    state = resting_model_state(model, course, samples, np.array([0.0, 0.0, 1.0]))
    environment = environment_tensors(course).to("cpu", torch.float32).expand(samples)
    prepared = model.prepare_live(environment)
    commands = torch.zeros(samples, model.horizon, 6)
    live = build_live_graph(state, commands, prepared.surfaces, **model.graph_constants())
    assert live.contact_edges.shape[0] == 0
    assert_fast_rollout_is_the_reference(model, state, environment, seed=3)


def test_samples_on_different_courses_take_the_reference_path(model):
    """Training batches mix courses (padded surfaces of different kinds): no fast path."""
    flat, walls = load_course("flat"), load_course("flat_obstacles")
    count = 1 + len(walls.boxes)
    environment = stack_environments(
        [environment_tensors(flat, surfaces=count), environment_tensors(walls, surfaces=count)]
    ).to("cpu", torch.float32)
    assert model.prepare_live(environment) is None
    state = resting_model_state(model, flat, 2, np.zeros(3))
    controls = torch.zeros(2, 20, 6)
    with torch.no_grad():
        fast = model.rollout(state, controls, environment, fast=True)
        reference = model.rollout(state, controls, environment, fast=False)
    assert torch.equal(fast.end_caps, reference.end_caps)


def test_the_oracle_returns_nothing_that_its_next_rollout_overwrites():
    from tensegrity_mpc.sim import TensegritySim
    from tensegrity_mpc.sim.oracle import MujocoOracle

    course = load_course("flat")
    sim = TensegritySim(course, seed=0)
    sim.reset()
    oracle = MujocoOracle(course, threads=1)
    start = sim.physics_state()
    first = oracle.rollout(start, np.ones((2, 20, 6)))
    kept = (first.end_caps.clone(), first.rest_lengths.clone())
    oracle.rollout(start, -np.ones((2, 20, 6)))  # the same shape: the buffer is reused
    assert torch.equal(first.end_caps, kept[0]) and torch.equal(first.rest_lengths, kept[1])


def test_navigate_refuses_a_device_it_cannot_use(tmp_path):
    from conftest import run_cli

    bogus = run_cli(
        "navigate", "--course", "flat", "--controller", "mppi", "--device", "tpu",
        "--out", str(tmp_path / "a"),
    )  # fmt: skip
    assert bogus.returncode == 2 and "--device must be cpu or cuda, got 'tpu'" in bogus.stderr
    assert not (tmp_path / "a").exists()
    if not torch.cuda.is_available():
        cuda = run_cli(
            "navigate", "--course", "flat", "--controller", "mppi", "--device", "cuda",
            "--out", str(tmp_path / "b"),
        )  # fmt: skip
        assert cuda.returncode == 2 and "no CUDA device" in cuda.stderr
        assert len(cuda.stderr.strip().splitlines()) == 1


def test_the_gnn_dynamics_runs_where_it_is_told(model):
    from tensegrity_mpc.interfaces import Observation, ObservationHistory
    from tensegrity_mpc.model.dynamics import GNNDynamics

    course = load_course("flat")
    dynamics = GNNDynamics(model, course, samples=2, device="cpu")
    first, _ = resting_observations(course, 0, 0)
    history = ObservationHistory(dynamics.command_history)
    history.reset(Observation(0.0, first.end_caps, first.rest_lengths))
    with torch.no_grad():
        prediction = dynamics.rollout(dynamics.belief(history), torch.zeros(2, 20, 6))
    assert prediction.end_caps.device.type == "cpu" == dynamics.device.type
