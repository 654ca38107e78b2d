"""The GNN: graph features, message passing, batched rollouts, training, checkpoints."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import collection_settings, noiseless_dataset, run_cli, untrained_model_and_batch

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.data.collect import collect
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.planning import PlanningSelection
from tensegrity_mpc.model import train as train_module
from tensegrity_mpc.model.checkpoint import load_model, read_checkpoint, save_checkpoint
from tensegrity_mpc.model.config import VARIANTS, ModelConfig, TrainConfig, load_train_config
from tensegrity_mpc.model.dynamics import GNNModel, rigid_rods, state_from_history
from tensegrity_mpc.model.environment import environment_tensors
from tensegrity_mpc.model.evaluate import evaluate_models, write_evaluation
from tensegrity_mpc.model.graph import build_graph
from tensegrity_mpc.model.train import (
    load_initial_weights,
    message_passing_steps_in,
    parameter_groups,
    train,
)
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.oracle import MujocoOracle

TINY_MODEL = {"latent": 8, "message_passing_steps": 2, "horizon": 5, "command_history": 3}


#: A two-step training config as a user writes it (top-level keys, then ``[model]``).
TINY_TOML = (
    "steps = 2\nbatch_size = 4\nvalidate_every = 1\nnormalizer_batches = 1\n"
    "validation_windows = 2\nselection_horizon = 0.2\nvalidation_fraction = 0.5\n"
    "[model]\nlatent = 8\nmessage_passing_steps = 1\nhorizon = 5\ncommand_history = 3\n"
)


def tiny_config(**changes) -> TrainConfig:
    values = dict(
        model=TINY_MODEL,
        steps=4,
        batch_size=4,
        validate_every=2,
        normalizer_batches=2,
        validation_windows=4,
        selection_horizon=0.2,
        validation_fraction=0.5,
        curriculum=[{"until_step": 2, "calls": 1}, {"until_step": 100, "calls": 2}],
    )
    values.update(changes)
    return TrainConfig.model_validate(values)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gnn") / "data"
    collect(
        collection_settings(
            courses=["flat_obstacles", "incline"], seed=3, end_cap_noise=0.0, rest_length_noise=0.0
        ),
        out,
    )
    return out


@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gnn") / "run"
    train([tiny_dataset], tiny_config(), out)
    return out


def _state_and_environment(course_name: str = "flat_obstacles", batch: int = 3):
    course = load_course(course_name)
    sim = TensegritySim(course, seed=0)
    first = sim.reset()
    rng = np.random.default_rng(0)
    second = sim.step(rng.uniform(-1, 1, 6))
    caps = np.stack([first.end_caps, second.end_caps])[None].repeat(batch, 0)
    caps = caps + rng.normal(0, 0.002, caps.shape)  # the samples differ a little
    state = state_from_history(
        caps,
        np.repeat(second.rest_lengths[None], batch, 0),
        rng.uniform(-1, 1, (batch, 3, 6)),
        3,
        0.01,
        dtype=torch.float64,
    )
    environment = environment_tensors(course).to("cpu", torch.float64).expand(batch)
    return state, environment


def test_variants_set_the_contact_flags():
    for name, flags in VARIANTS.items():
        config = TrainConfig(variant=name)
        assert {key: getattr(config.model, key) for key in flags} == flags
    assert TrainConfig(variant="flat_ground").model.flat_ground_only
    with pytest.raises(ValueError, match="unknown variant"):
        TrainConfig(variant="magic")


def test_the_graph_has_fixed_shapes_and_masked_contacts():
    state, environment = _state_and_environment()
    settings = ModelConfig(**TINY_MODEL).graph_settings()
    params = RobotParameters()
    graph = build_graph(
        state,
        torch.zeros(3, 5, 6, dtype=torch.float64),
        environment,
        settings,
        params.rod_radius,
        params.end_cap_radius,
        torch.from_numpy(params.passive_rest_lengths()),
        torch.ones(9, dtype=torch.float64),
    )
    surfaces = environment.count
    assert graph.robot_nodes.shape[:2] == (3, 9)
    assert graph.body_edges.shape[:2] == (3, 18) and graph.cable_edges.shape[:2] == (3, 18)
    assert graph.contact_edges.shape[:2] == (3, 9 * surfaces)
    assert graph.self_edges.shape[:2] == (3, 6)
    # The robot rests on the floor: three end caps touch the plane (surface 0).
    ground = graph.contact_mask[:, :9]
    assert ground.sum(dim=1).min() >= 3
    # Far from the walls: no wall contacts.
    assert not graph.contact_mask[:, 9:].any()


def test_message_passing_updates_node_and_edge_latents():
    torch.manual_seed(0)
    model = GNNModel(ModelConfig(**TINY_MODEL), RobotParameters()).double()
    state, environment = _state_and_environment()
    graph = model.graph(state, torch.zeros(3, 5, 6, dtype=torch.float64), environment)
    n = model.normalizers
    trace: list = []
    model.network(
        n["robot_nodes"](graph.robot_nodes),
        graph.environment_nodes,
        {
            "body": graph.body_edges,
            "cable": graph.cable_edges,
            "contact": graph.contact_edges,
            "self": graph.self_edges,
        },
        {"contact": graph.contact_mask, "self": graph.self_mask},
        trace=trace,
    )
    assert len(trace) == 1 + model.config.message_passing_steps
    for before, after in itertools.pairwise(trace):
        for key in ("nodes", "body", "cable", "contact", "self"):
            assert not torch.allclose(before[key], after[key]), key


def test_contact_features_reach_the_prediction():
    """The same robot lifted 0.3 m off the floor loses its contacts: the output changes."""
    torch.manual_seed(0)
    model = GNNModel(ModelConfig(**TINY_MODEL), RobotParameters()).double()
    state, environment = _state_and_environment()
    commands = torch.zeros(3, 5, 6, dtype=torch.float64)
    base = model.step(state, commands, environment).velocity_change
    lift = torch.tensor([0, 0, 0.3], dtype=torch.float64)
    high = type(state)(
        end_caps=state.end_caps + lift,
        velocities=state.velocities,
        rest_lengths=state.rest_lengths,
        command_history=state.command_history,
    )
    assert not torch.allclose(model.step(high, commands, environment).velocity_change, base)
    # Translating robot and environment together in the plane changes nothing.
    shift = torch.tensor([0.2, -0.1, 0.0], dtype=torch.float64)
    moved_state = type(state)(
        end_caps=state.end_caps + shift,
        velocities=state.velocities,
        rest_lengths=state.rest_lengths,
        command_history=state.command_history,
    )
    moved_environment = type(environment)(
        kinds=environment.kinds,
        centers=environment.centers + shift,
        rotations=environment.rotations,
        half_sizes=environment.half_sizes,
        mask=environment.mask,
    )
    torch.testing.assert_close(
        model.step(moved_state, commands, moved_environment).velocity_change, base
    )


def test_batched_rollout_equals_rolling_each_sample_alone():
    torch.manual_seed(1)
    model = GNNModel(ModelConfig(**TINY_MODEL), RobotParameters()).double()
    state, environment = _state_and_environment()
    controls = torch.rand(3, 17, 6, dtype=torch.float64) * 2 - 1
    with torch.no_grad():
        batched = model.rollout(state, controls, environment)
        assert batched.end_caps.shape == (3, 17, 6, 3) and batched.rest_lengths.shape == (3, 17, 6)
        for i in range(3):
            single_state = type(state)(
                end_caps=state.end_caps[i : i + 1],
                velocities=state.velocities[i : i + 1],
                rest_lengths=state.rest_lengths[i : i + 1],
                command_history=state.command_history[i : i + 1],
            )
            single_environment = (
                environment_tensors(load_course("flat_obstacles"))
                .to("cpu", torch.float64)
                .expand(1)
            )
            alone = model.rollout(single_state, controls[i : i + 1], single_environment)
            torch.testing.assert_close(alone.end_caps[0], batched.end_caps[i], atol=1e-10, rtol=0)


def test_the_motor_model_gives_the_simulators_rest_lengths_up_to_the_winch_limits():
    sim = TensegritySim(load_course("flat"), seed=0)
    observation = sim.reset()
    rng = np.random.default_rng(0)
    # Beyond [-1, 1] and mostly reeling in: several winches reach their inner limit.
    commands = rng.normal(0.6, 0.8, (300, 6))
    rest = np.array([sim.step(u).rest_lengths for u in commands])
    params = RobotParameters()
    assert (rest <= params.min_rest_length + 1e-9).sum() > 20
    model = GNNModel(ModelConfig(**TINY_MODEL, exact_rest_lengths=True), params).double()
    predicted = model.motor_rest_lengths(
        torch.as_tensor(observation.rest_lengths[None]), torch.as_tensor(commands[None])
    )
    np.testing.assert_allclose(predicted[0].numpy(), rest, atol=1e-12, rtol=0)


def test_a_model_with_exact_rest_lengths_predicts_the_motor_models_on_both_paths():
    torch.manual_seed(1)
    config = ModelConfig(**TINY_MODEL, exact_rest_lengths=True)
    model = GNNModel(config, RobotParameters()).double()
    state, environment = _state_and_environment()
    controls = torch.rand(3, 17, 6, dtype=torch.float64) * 2 - 1
    with torch.no_grad():
        fast = model.rollout(state, controls, environment)
        reference = model.rollout(state, controls, environment, fast=False)
        learned = GNNModel(ModelConfig(**TINY_MODEL), RobotParameters()).double()
        learned.load_state_dict(model.state_dict())
        learned_rest = learned.rollout(state, controls, environment).rest_lengths
    expected = model.motor_rest_lengths(state.rest_lengths, controls)
    torch.testing.assert_close(fast.rest_lengths, expected, atol=1e-12, rtol=0)
    torch.testing.assert_close(reference.rest_lengths, expected, atol=1e-12, rtol=0)
    assert (learned_rest - expected).abs().max() > 1e-4  # the untrained decoder's differ


def test_rollouts_keep_rods_rigid():
    torch.manual_seed(2)
    model = GNNModel(ModelConfig(**TINY_MODEL), RobotParameters()).double()
    state, environment = _state_and_environment()
    with torch.no_grad():
        caps = model.rollout(
            state, torch.zeros(3, 10, 6, dtype=torch.float64), environment
        ).end_caps
    lengths = (caps[..., 1::2, :] - caps[..., 0::2, :]).norm(dim=-1)
    torch.testing.assert_close(lengths, torch.full_like(lengths, 0.33))
    caps = torch.randn(4, 6, 3, dtype=torch.float64)
    fixed = rigid_rods(caps, 0.33)
    torch.testing.assert_close(fixed[:, 0::2] + fixed[:, 1::2], caps[:, 0::2] + caps[:, 1::2])


def test_the_mujoco_oracle_reproduces_the_simulator():
    course = load_course("flat")
    sim = TensegritySim(course, seed=0)
    sim.reset()
    start = sim.physics_state()
    controls = np.random.default_rng(0).uniform(-1, 1, (2, 30, 6))
    truth = []
    for sample in controls:
        sim.set_physics_state(start)
        truth.append([sim.step(u).end_caps for u in sample])
    prediction = MujocoOracle(course).rollout(start, controls)
    assert prediction.end_caps.shape == (2, 30, 6, 3)
    np.testing.assert_allclose(prediction.end_caps.numpy(), np.array(truth), atol=1e-9)


def test_training_writes_checkpoints_with_provenance(trained: Path, tiny_dataset: Path):
    payload = read_checkpoint(trained / "best.pt")
    assert payload["step"] >= 2 and np.isfinite(payload["best"]["e_pos"])
    assert payload["dataset_manifests"][0]["settings"]["controller"] == "primitives"
    assert payload["robot_parameters"]["rod_length"] == 0.33
    assert "optimizer" in payload and payload["train_config"]["model"]["latent"] == 8
    model, _ = load_model(trained / "best.pt")
    counts = model.normalizers["velocity_change"].count
    assert counts > 0, "normaliser statistics are saved in the checkpoint"
    history = json.loads((trained / "history.json").read_text())
    assert history[-1]["step"] == 4


def test_resume_continues_exactly(tiny_dataset: Path, tmp_path: Path):
    straight = tmp_path / "straight"
    train([tiny_dataset], tiny_config(), straight)
    split = tmp_path / "split"

    def stop_after_two(step, total, loss, record):
        if step == 2:
            raise KeyboardInterrupt  # killed right after the step-2 checkpoint

    with pytest.raises(KeyboardInterrupt):
        train([tiny_dataset], tiny_config(), split, progress=stop_after_two)
    assert read_checkpoint(split / "latest.pt")["step"] == 2
    train([tiny_dataset], tiny_config(), split, resume=True)
    first = read_checkpoint(straight / "latest.pt")["state_dict"]
    second = read_checkpoint(split / "latest.pt")["state_dict"]
    for key in first:
        torch.testing.assert_close(first[key], second[key], atol=1e-6, rtol=1e-5)


def test_a_nan_loss_stops_training_and_keeps_the_last_good_checkpoint(
    tiny_dataset: Path, tmp_path: Path, monkeypatch
):
    out = tmp_path / "nan"
    original = train_module.rollout_loss
    calls = {"count": 0}

    def poisoned(*args, **kwargs):
        calls["count"] += 1
        loss = original(*args, **kwargs)
        return loss * float("nan") if calls["count"] == 3 else loss

    monkeypatch.setattr(train_module, "rollout_loss", poisoned)
    with pytest.raises(UserError, match=r"loss is nan at step 2 \(episodes data/episode-"):
        train([tiny_dataset], tiny_config(), out)
    assert read_checkpoint(out / "latest.pt")["step"] == 2


def test_the_turn_error_is_the_squared_sine_of_the_heading_error():
    from tensegrity_mpc.geometry import rotation_about_z
    from tensegrity_mpc.model.metrics import turn_error

    caps = TensegritySim(load_course("flat_obstacles"), seed=0).reset().end_caps
    centre = caps.mean(0)
    turned = (caps - centre) @ rotation_about_z(np.radians(5.0)).T + centre + [0.3, -0.1, 0.0]
    truth = torch.as_tensor(caps)
    assert turn_error(torch.as_tensor(turned), truth).item() == pytest.approx(
        np.sin(np.radians(5.0)) ** 2, rel=1e-9
    )
    # Moved without turning: no error; each rod reversed (the axis is a line): no error.
    assert turn_error(truth + 0.2, truth).item() == pytest.approx(0.0, abs=1e-20)
    reversed_rods = truth.reshape(3, 2, 3).flip(1).reshape(6, 3)
    assert turn_error(reversed_rods, truth).item() == pytest.approx(0.0, abs=1e-20)


def test_the_turn_loss_adds_its_weighted_error_to_the_rollout_loss(tiny_dataset: Path):
    from tensegrity_mpc.data.windows import TrajectoryDataset
    from tensegrity_mpc.model.metrics import turn_error
    from tensegrity_mpc.model.train import TURN_SCALE, WindowSampler, rollout_loss

    config = tiny_config(normalizer_batches=2)
    data = TrajectoryDataset([tiny_dataset])
    sampler = WindowSampler(data, list(range(len(data.episodes))), config, RobotParameters(), 8)
    model, batch = untrained_model_and_batch(sampler, calls=2)
    with torch.no_grad():
        parts: dict[str, float] = {}
        with_turn = rollout_loss(
            model, batch, 2, config.model_copy(update={"turn_weight": 3.0}), parts
        )
        without = rollout_loss(model, batch, 2, config)
        h = model.horizon
        first = model.step(batch.state, batch.future_commands[:, :h], batch.environment)
        second = model.step(first.state, batch.future_commands[:, h : 2 * h], batch.environment)
        errors = [
            turn_error(output.end_caps, batch.future_end_caps[:, call * h : (call + 1) * h]).mean()
            for call, output in enumerate((first, second))
        ]
    expected = 3.0 * sum(error.item() for error in errors) / 2 / TURN_SCALE**2
    assert expected > 0
    assert (with_turn - without).item() == pytest.approx(expected, rel=1e-4)
    assert parts["turn"] == pytest.approx(expected, rel=1e-6)


def test_training_with_the_turn_loss_records_its_share(tiny_dataset: Path, tmp_path: Path):
    train([tiny_dataset], tiny_config(turn_weight=2.0), tmp_path / "turn")
    history = json.loads((tmp_path / "turn" / "history.json").read_text())
    assert history[-1]["turn_loss"] > 0 and "ranking_loss" not in history[-1]
    assert history[-1]["turn_loss"] < history[-1]["loss"]


def test_bad_checkpoints_are_refused(trained: Path, tmp_path: Path):
    with pytest.raises(UserError, match="no such file"):
        load_model(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(UserError, match="unreadable"):
        load_model(garbage)
    payload = read_checkpoint(trained / "best.pt")
    other = dict(payload, robot_parameters=dict(payload["robot_parameters"], rod_length=0.3))
    save_checkpoint(tmp_path / "other.pt", other)
    with pytest.raises(UserError, match=r"trained for other robot parameters \(rod_length\)"):
        load_model(tmp_path / "other.pt")
    broken = dict(payload, train_config=dict(payload["train_config"], model={"latent": 16}))
    save_checkpoint(tmp_path / "broken.pt", broken)
    with pytest.raises(UserError, match="its model cannot be built"):
        load_model(tmp_path / "broken.pt")


def test_bad_training_input_is_refused(tmp_path: Path):
    config = tmp_path / "train.toml"
    config.write_text("steps = 10\nlearning_rat = 0.1\n")
    with pytest.raises(UserError, match="field 'learning_rat': unknown key"):
        load_train_config(config)
    with pytest.raises(UserError, match=r"no manifest\.json"):
        train([tmp_path], tiny_config(), tmp_path / "out")


def test_train_and_evaluate_on_the_cli(tiny_dataset: Path, trained: Path, tmp_path: Path):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY_TOML)
    run = tmp_path / "run"
    result = run_cli(
        "train",
        str(tiny_dataset),
        "--config",
        str(config),
        "--variant",
        "edges_only",
        "--out",
        str(run),
    )
    assert result.returncode == 0, result.stderr
    assert (
        run / "best.pt"
    ).exists() and "best validation 0.2 s rollout" in result.stdout  # selection_horizon
    again = run_cli("train", str(tiny_dataset), "--config", str(config), "--out", str(run))
    assert again.returncode == 2 and "holds a training run" in again.stderr
    tuned = tmp_path / "tuned"
    common = [str(tiny_dataset), "--config", str(config), "--variant", "edges_only"]
    fine = run_cli("train", *common, "--initial", str(run / "best.pt"), "--out", str(tuned))
    assert fine.returncode == 0, fine.stderr
    assert read_checkpoint(tuned / "best.pt")["initial_checkpoint"] == str(run / "best.pt")
    other = run_cli(
        "train", *common, "--initial", str(trained / "best.pt"), "--out", str(tmp_path / "x")
    )
    assert other.returncode == 2 and len(other.stderr.strip().splitlines()) == 1
    assert "its model does not match the training config's" in other.stderr
    evaluation = tmp_path / "evaluation"
    result = run_cli(
        "evaluate-model",
        "--model",
        f"full={trained / 'best.pt'}",
        "--model",
        f"edges={run / 'best.pt'}",
        "--data",
        str(tiny_dataset),
        "--starts",
        "2",
        "--horizon",
        "0.3",
        "--out",
        str(evaluation),
    )
    assert result.returncode == 0, result.stderr
    results = json.loads((evaluation / "evaluation.json").read_text())
    assert set(results["models"]) == {"full", "edges", "stationary"}
    assert set(results["courses"]) == {"flat_obstacles", "incline"}
    assert len(results["models"]["full"]["courses"]["all"]["e_pos_curve"]) == 30
    assert (evaluation / "error_vs_horizon.png").stat().st_size > 0
    assert "| incline |" in (evaluation / "ablation.md").read_text()


def test_evaluate_in_python(trained: Path, tiny_dataset: Path, tmp_path: Path):
    results = evaluate_models({"tiny": trained / "best.pt"}, [tiny_dataset], starts=1, horizon=0.1)
    paths = write_evaluation(results, tmp_path)
    assert paths["csv"].read_text().startswith("model,course,windows,e_pos_m,e_rot_deg")


def test_normalizer_statistics_follow_updates_and_loads():
    from tensegrity_mpc.model.network import Normalizer

    normalizer = Normalizer(2)
    values = torch.tensor([[1.0, 2.0], [3.0, 6.0]])
    normalizer.accumulate(values)
    first = normalizer(values).clone()
    torch.testing.assert_close(first, torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))
    normalizer.accumulate(torch.tensor([[5.0, 10.0]]))  # new statistics, not the cached ones
    assert not torch.allclose(normalizer(values), first)
    other = Normalizer(2)
    other(values)  # fills its cache with empty statistics
    other.load_state_dict(normalizer.state_dict())
    torch.testing.assert_close(other(values), normalizer(values))


@pytest.fixture(scope="module")
def planning_episodes(tmp_path_factory) -> Path:
    """One 3 s primitives episode on a training course: states for a 2 s horizon."""
    return noiseless_dataset(
        tmp_path_factory,
        "planning",
        courses=["flat_obstacles"],
        episodes=1,
        seed=5,
        episode_duration=3.0,
    )


PLANNING = dict(planning_states=2, planning_samples=8, planning_preset="tuned")


def test_training_can_choose_its_model_by_planning_accuracy(
    tiny_dataset: Path, planning_episodes: Path, tmp_path: Path
):
    config = tiny_config(steps=6, selection_metric="spearman", **PLANNING)
    summary = train(
        [tiny_dataset],
        config,
        tmp_path / "run",
        planning_episodes=planning_episodes,
        planning_score=PlanningSelection,
    )
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    measured = [record["validation_spearman"] for record in history]
    assert len(measured) == 3 and all(-1.0 <= value <= 1.0 for value in measured)
    # best.pt is the validation with the highest Spearman (the first of equals), whatever
    # its e_pos.
    first_best = int(np.argmax(measured))
    assert summary["best"]["step"] == history[first_best]["step"]
    assert summary["best"]["spearman"] == measured[first_best]
    best = read_checkpoint(tmp_path / "run" / "best.pt")
    assert best["step"] == history[first_best]["step"]
    assert best["planning_episodes"] == str(planning_episodes)
    # Measured, not chosen by, when the metric is e_pos.
    plain = train(
        [tiny_dataset],
        tiny_config(steps=2, **PLANNING),
        tmp_path / "plain",
        planning_episodes=planning_episodes,
        planning_score=PlanningSelection,
    )
    assert "spearman" in plain["best"]
    plain_history = json.loads((tmp_path / "plain" / "history.json").read_text())
    assert plain["best"]["e_pos"] == min(r["validation_e_pos"] for r in plain_history)


def test_the_planning_selection_scores_with_evaluate_planning(
    tiny_dataset: Path, planning_episodes: Path, trained: Path
):
    """The Spearman training measures is evaluate-planning's on the same states."""
    from tensegrity_mpc.experiments.planning import checkpoint_factory, evaluate_planning

    config = tiny_config(**PLANNING)
    selection = PlanningSelection(planning_episodes, config)
    model, _ = load_model(trained / "best.pt")
    model.eval()
    results = evaluate_planning(
        {"model": checkpoint_factory(trained / "best.pt", 8)},
        planning_episodes,
        states=2,
        samples=8,
        preset="tuned",
    )
    assert len(selection.states) == 2
    assert selection(model) == pytest.approx(results["models"]["model"]["all"]["spearman"])


def test_planning_selection_refuses_bad_input(
    tiny_dataset: Path, planning_episodes: Path, tmp_path: Path
):
    with pytest.raises(UserError, match='selection_metric = "spearman" needs --planning-episodes'):
        train([tiny_dataset], tiny_config(selection_metric="spearman"), tmp_path / "a")
    assert not (tmp_path / "a").exists(), "nothing written"
    held_out = tmp_path / "held_out"
    collect(
        collection_settings(courses=["obstacle_course_3d"], episodes=1, episode_duration=3.0),
        held_out,
        training=False,
    )
    with pytest.raises(UserError, match=r"--planning-episodes .* kept out of training"):
        train(
            [tiny_dataset],
            tiny_config(**PLANNING),
            tmp_path / "b",
            planning_episodes=held_out,
            planning_score=PlanningSelection,
        )
    assert not (tmp_path / "b").exists(), "nothing written"
    run = tmp_path / "c"
    train(
        [tiny_dataset],
        tiny_config(steps=2, **PLANNING),
        run,
        planning_episodes=planning_episodes,
        planning_score=PlanningSelection,
    )
    with pytest.raises(UserError, match=r"--resume: .* was trained with --planning-episodes"):
        train([tiny_dataset], tiny_config(steps=2, **PLANNING), run, resume=True)
    bad = tmp_path / "bad.toml"
    bad.write_text('planning_preset = "fast"\n')
    with pytest.raises(UserError, match="planning_preset"):
        load_train_config(bad)


def test_planning_selection_on_the_cli(tiny_dataset: Path, planning_episodes: Path, tmp_path: Path):
    config = tmp_path / "tiny.toml"
    config.write_text(
        'selection_metric = "spearman"\nplanning_states = 1\nplanning_samples = 8\n'
        'planning_preset = "tuned"\n' + TINY_TOML
    )
    common = ["train", str(tiny_dataset), "--config", str(config)]
    result = run_cli(
        *common, "--planning-episodes", str(planning_episodes), "--out", str(tmp_path / "run")
    )
    assert result.returncode == 0, result.stderr
    assert "planning Spearman" in result.stdout and "(chosen by spearman)" in result.stdout
    missing = run_cli(*common, "--out", str(tmp_path / "other"))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1
    assert "--planning-episodes" in missing.stderr


def test_the_selection_metric_decides_which_validation_is_better():
    from tensegrity_mpc.model.train import better

    worse_e_pos_better_ranking = {"e_pos": 0.002, "e_rot": 0.1, "step": 4, "spearman": 0.9}
    best = {"e_pos": 0.001, "e_rot": 0.1, "step": 2, "spearman": 0.8}
    assert better(worse_e_pos_better_ranking, best, "spearman")
    assert not better(worse_e_pos_better_ranking, best, "e_pos")
    assert better(worse_e_pos_better_ranking, {"e_pos": 1.0, "step": -1}, "spearman")


# Deepening a trained GNN (TrainConfig.deepen_initial): more message-passing steps, started
# as the identity, so the deeper model first predicts what the initial one did.

DEEPER = dict(TINY_MODEL, message_passing_steps=4)


def test_a_deepened_model_predicts_what_the_initial_one_did(trained: Path):
    initial, _ = load_model(trained / "best.pt")
    config = tiny_config(model=DEEPER, deepen_initial=True)
    deeper = GNNModel(config.model, RobotParameters())
    assert load_initial_weights(deeper, trained / "best.pt", config) == 2
    assert message_passing_steps_in(deeper.state_dict()) == 4
    initial, deeper = initial.double(), deeper.double()
    state, environment = _state_and_environment("low_clearance")
    controls = torch.rand(3, 12, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        for fast in (True, False):
            before = initial.rollout(state, controls, environment, fast=fast)
            after = deeper.rollout(state, controls, environment, fast=fast)
            torch.testing.assert_close(after.end_caps, before.end_caps, atol=0, rtol=0)
            torch.testing.assert_close(after.rest_lengths, before.rest_lengths, atol=0, rtol=0)
    # Not trivially: a model whose added steps are not the identity predicts otherwise.
    with torch.no_grad():
        deeper.network.node_updates[3][-1].weight.fill_(1.0)
        moved = deeper.rollout(state, controls, environment)
    assert (moved.end_caps - before.end_caps).abs().max() > 1e-6


def test_deepened_training_learns_the_added_steps_at_their_own_rate(
    tiny_dataset: Path, trained: Path, tmp_path: Path
):
    config = tiny_config(model=DEEPER, deepen_initial=True, added_steps_learning_rate=1e-2)
    out = tmp_path / "deeper"
    train([tiny_dataset], config, out, initial_checkpoint=trained / "best.pt")
    payload = read_checkpoint(out / "latest.pt")
    assert payload["deepened_from_steps"] == 2
    rates = [group["initial_lr"] for group in payload["optimizer"]["param_groups"]]
    assert rates == [config.learning_rate, 1e-2]
    gain = payload["state_dict"]["network.node_updates.3.3.weight"]
    assert gain.abs().max() > 0, "the added steps learn from zero gain"
    # The steps it was given moved less than the added ones, at a tenth of the rate.
    kept = read_checkpoint(trained / "best.pt")["state_dict"]["network.node_updates.1.3.weight"]
    moved = (payload["state_dict"]["network.node_updates.1.3.weight"] - kept).abs().max()
    assert moved < gain.abs().max()


def test_a_deepened_training_resumes_exactly(tiny_dataset: Path, trained: Path, tmp_path: Path):
    config = tiny_config(model=DEEPER, deepen_initial=True, added_steps_learning_rate=1e-2)
    straight, split = tmp_path / "straight", tmp_path / "split"
    train([tiny_dataset], config, straight, initial_checkpoint=trained / "best.pt")

    def stop_after_two(step, total, loss, record):
        if step == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(
            [tiny_dataset],
            config,
            split,
            progress=stop_after_two,
            initial_checkpoint=trained / "best.pt",
        )
    train([tiny_dataset], config, split, resume=True, initial_checkpoint=trained / "best.pt")
    first = read_checkpoint(straight / "latest.pt")["state_dict"]
    second = read_checkpoint(split / "latest.pt")["state_dict"]
    for key in first:
        torch.testing.assert_close(first[key], second[key], atol=1e-6, rtol=1e-5)


def test_one_optimiser_group_unless_deepened_with_a_rate_of_its_own():
    model = GNNModel(ModelConfig(**DEEPER), RobotParameters())
    plain = tiny_config(model=DEEPER)
    assert len(parameter_groups(model, plain, None)) == 1
    deepened = tiny_config(model=DEEPER, deepen_initial=True, added_steps_learning_rate=1e-2)
    kept, added = parameter_groups(model, deepened, 2)
    assert len(kept["params"]) + len(added["params"]) == len(list(model.parameters()))
    # Two steps of 4 edge updates and one node update, 6 tensors each (2 linear, 1 norm).
    assert len(added["params"]) == 2 * 5 * 6


def test_bad_deepening_is_refused(tiny_dataset: Path, trained: Path, tmp_path: Path):
    with pytest.raises(UserError, match="must be the same, but for more message-passing"):
        config = tiny_config(model=dict(DEEPER, latent=16), deepen_initial=True)
        train([tiny_dataset], config, tmp_path / "a", initial_checkpoint=trained / "best.pt")
    shallower = tiny_config(model=dict(TINY_MODEL, message_passing_steps=1), deepen_initial=True)
    with pytest.raises(UserError, match="2 message-passing steps, more than"):
        train([tiny_dataset], shallower, tmp_path / "b", initial_checkpoint=trained / "best.pt")
    with pytest.raises(UserError, match="deepen_initial = true needs an initial checkpoint"):
        train([tiny_dataset], tiny_config(model=DEEPER, deepen_initial=True), tmp_path / "c")
    with pytest.raises(UserError, match=r"\(variant and \[model\] must be the same\)"):
        train(
            [tiny_dataset],
            tiny_config(model=DEEPER),
            tmp_path / "d",
            initial_checkpoint=trained / "best.pt",
        )
    for name in "abcd":
        assert not (tmp_path / name).exists(), "nothing written"
    # Deepening to the depth it already has is a plain fine-tune: one optimiser group.
    same = tiny_config(deepen_initial=True, added_steps_learning_rate=1e-2)
    train([tiny_dataset], same, tmp_path / "f", initial_checkpoint=trained / "best.pt")
    payload = read_checkpoint(tmp_path / "f" / "latest.pt")
    assert payload["deepened_from_steps"] is None
    assert len(payload["optimizer"]["param_groups"]) == 1
    with pytest.raises(ValueError, match="added_steps_learning_rate needs deepen_initial"):
        TrainConfig.model_validate({"added_steps_learning_rate": 1e-3})
    toml = tmp_path / "bad.toml"
    toml.write_text("added_steps_learning_rate = 1e-3\n")
    result = run_cli(
        "train", str(tiny_dataset), "--config", str(toml), "--out", str(tmp_path / "e")
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "added_steps_learning_rate needs deepen_initial" in result.stderr
