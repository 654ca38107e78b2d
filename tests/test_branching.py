"""collect-candidates: the planner's candidates played by the simulator from recorded states."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import collection_settings, run_cli, untrained_model_and_batch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.data.episode import STATE_KEYS, load_episode
from tensegrity_mpc.data.manifest import read_manifest
from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.experiments.branching import branch_episode, collect_candidates
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.contact_windows import sampling_probabilities, windows_in_contact
from tensegrity_mpc.model.train import WindowSampler
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim.simulator import ObservationNoise, TensegritySim

# The hybrid's preset: a 2 s horizon, so 3 s source episodes hold a state and its horizon.
SETTINGS = dict(states=2, candidates=3, samples=8, preset="tuned", history=10, seed=5)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """One noisy random-primitive episode of 3 s on flat_obstacles (physics states kept)."""
    from tensegrity_mpc.data.collect import collect

    out = tmp_path_factory.mktemp("source") / "data"
    collect(collection_settings(courses=["flat_obstacles"], episodes=1, episode_duration=3.0), out)
    return out


@pytest.fixture(scope="module")
def branched(source: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("branched") / "data"
    collect_candidates(source, out, **SETTINGS)
    return out


def test_each_candidate_follows_the_recorded_history(source: Path, branched: Path):
    manifest = read_manifest(branched)
    assert len(manifest.episodes) == 2 * 3  # states x candidates
    assert manifest.settings.controller == "candidates"
    assert manifest.provenance["candidates"]["candidates"] == 3
    original = load_episode(source / "episode-000000.npz")
    candidates = set()
    for entry in manifest.episodes:
        episode = load_episode(branched / entry.file)
        branch = episode.metadata["branch"]
        index = branch["index"]
        candidates.add((index, branch["candidate"]))
        assert episode.steps == entry.steps == 10 + 200  # the history, then 2 s
        # The history is the recorded one, observations and commands alike ...
        for key in STATE_KEYS:
            np.testing.assert_array_equal(episode[key][:10], original[key][index - 10 : index])
        np.testing.assert_array_equal(
            episode["commands"][:10], original["commands"][index - 10 : index]
        )
        # ... and the branch starts from the recorded state itself.
        np.testing.assert_array_equal(
            episode["true_end_caps"][10], original["true_end_caps"][index]
        )
        assert [episode.mode_names[m] for m in episode["modes"][[9, 10]]] == [
            "executed",
            "candidate",
        ]
    assert len({index for index, _ in candidates}) == 2
    assert len(candidates) == 6  # no candidate played twice


def test_the_executed_commands_replay_the_recorded_episode(source: Path):
    original = load_episode(source / "episode-000000.npz")
    course = Course.model_validate(original.metadata["course"])
    sim = TensegritySim(course, noise=ObservationNoise(**original.metadata["noise"]))
    index = 50
    replay = branch_episode(sim, original, index, original["commands"][index:], 10, {}, seed=0)
    np.testing.assert_allclose(
        replay["true_end_caps"][10:], original["true_end_caps"][index:], atol=1e-9
    )


def test_a_stopped_run_resumes_to_the_same_dataset(source: Path, branched: Path, tmp_path: Path):
    out = tmp_path / "data"
    collect_candidates(source, out, **SETTINGS)
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    dropped = manifest["episodes"].pop(3)  # as if stopped before these were written
    manifest["episodes"].pop()
    manifest_path.write_text(json.dumps(manifest))
    (out / dropped["file"]).unlink()
    collect_candidates(source, out, **SETTINGS)
    assert read_manifest(out).episodes == read_manifest(branched).episodes
    for entry in read_manifest(out).episodes:
        again, first = load_episode(out / entry.file), load_episode(branched / entry.file)
        for key in (*STATE_KEYS, "commands"):
            np.testing.assert_array_equal(again[key], first[key])


def test_training_reads_it_beside_its_source(source: Path, branched: Path):
    dataset = TrajectoryDataset([source, branched])
    assert [episode.dataset for episode in dataset.episodes] == [0] + [1] * 6
    index = dataset.window_index(list(range(7)), history=10, horizon=200)
    # Two 2 s windows per candidate: from the branch point and from the sample before it
    # (whose first command is the last recorded one).
    assert (index[:, 0] > 0).sum() == 12


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (("--candidates", "17", "--samples", "16"), "--candidates must be in [1, --samples = 16]"),
        (("--preset", "brisk"), "--preset: Input should be 'paper'"),
        (("--states", "1", "--history", "400"), "no episode is long enough"),
    ],
)
def test_bad_arguments_are_refused_in_one_line(source, arguments, message, tmp_path: Path):
    out = tmp_path / "data"
    result = run_cli("collect-candidates", "--episodes", str(source), "--out", str(out), *arguments)
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert not (out / "manifest.json").exists()


def test_a_folder_holding_another_dataset_is_refused(source: Path, branched: Path):
    settings = {**SETTINGS, "candidates": 2}
    result = run_cli(
        "collect-candidates",
        "--episodes",
        str(source),
        "--out",
        str(branched),
        *(f"--{key}={value}" for key, value in settings.items()),
    )
    assert result.returncode != 0
    assert "holds another dataset (different candidates)" in result.stderr, result.stderr
    assert len(read_manifest(branched).episodes) == 6


def test_shares_split_the_draws_between_folders_whatever_their_windows():
    in_contact = np.array([True, False, False, False, False])
    folders = np.array([0, 0, 0, 0, 1])
    probabilities = sampling_probabilities(in_contact, 3.0, folders, (1.0, 3.0))
    assert probabilities[:4].sum() == pytest.approx(0.25)
    assert probabilities[4] == pytest.approx(0.75)
    assert probabilities[0] == pytest.approx(3 * probabilities[1])  # contact, within folder 0
    # A folder without a window of this length gives its share to the others.
    only = sampling_probabilities(in_contact[:4], 1.0, folders[:4], (1.0, 3.0))
    assert only == pytest.approx([0.25] * 4)


def test_windows_in_contact_of_interleaved_episodes_match_one_by_one():
    rng = np.random.default_rng(0)
    flags = [rng.random(30) < 0.1 for _ in range(5)]
    index = np.stack([rng.integers(0, 5, 200), rng.integers(0, 25, 200)], axis=1)
    expected = [bool(flags[e][t : t + 4].any()) for e, t in index]  # t .. t + 3
    assert windows_in_contact(flags, index, 3).tolist() == expected


def test_the_sampler_draws_each_folder_its_share(source: Path, branched: Path):
    data = TrajectoryDataset([source, branched])
    config = TrainConfig(dataset_shares=(1.0, 3.0), batch_size=4000)
    sampler = WindowSampler(data, list(range(len(data.episodes))), config, RobotParameters(), 8)
    index = sampler.index(200)
    draws = np.random.default_rng(0).choice(len(index), 4000, p=sampler.probabilities(200))
    from_branches = (index[draws, 0] > 0).mean()
    assert 0.72 < from_branches < 0.78  # 12 of the 104 windows, drawn 3 in 4 times


def test_shares_that_do_not_match_the_folders_are_refused_in_one_line(
    source: Path, branched: Path, tmp_path: Path
):
    config = tmp_path / "train.toml"
    config.write_text("steps = 2\ndataset_shares = [1.0, 2.0, 3.0]\n", encoding="utf-8")
    out = tmp_path / "run"
    result = run_cli(
        "train", str(source), str(branched), "--config", str(config), "--out", str(out)
    )
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "dataset_shares has 3 shares for 2 dataset folders" in result.stderr, result.stderr
    assert not out.exists()
    config.write_text("dataset_shares = [1.0, 0.0]\n", encoding="utf-8")
    result = run_cli(
        "train", str(source), str(branched), "--config", str(config), "--out", str(out)
    )
    assert result.returncode != 0 and "dataset_shares" in result.stderr + result.stdout
    assert len((result.stderr + result.stdout).strip().splitlines()) == 1


def test_a_candidate_episode_replays_exactly(branched: Path):
    from tensegrity_mpc.data.collect import replay_episode

    assert replay_episode(branched / "episode-000004.npz") <= 1e-10


def _ranking_sampler(source: Path, branched: Path, **settings) -> WindowSampler:
    data = TrajectoryDataset([source, branched])
    config = TrainConfig(
        ranking_weight=1.0, ranking_groups=2, ranking_candidates=3, batch_size=8, **settings
    )
    return WindowSampler(data, list(range(len(data.episodes))), config, RobotParameters(), 8)


def test_candidate_groups_are_the_candidates_of_one_state(source: Path, branched: Path):
    sampler = _ranking_sampler(source, branched)
    groups = sampler.candidate_groups(200)
    # Two states of three candidates each (the source episode is in no group).
    assert [group.tolist() for group in groups] == [[1, 2, 3], [4, 5, 6]]
    assert sampler.candidate_groups(201) == []  # longer than the candidates' 2 s
    batch = sampler.random_batch(np.random.default_rng(3), calls=10)
    assert batch.groups.shape == (2, 3) and batch.groups[0, 0] == 2  # after 2 random rows
    caps = batch.state.end_caps
    for group in batch.groups:
        # One history, rotation and noise per group: the candidates start alike ...
        assert torch.equal(caps[group[1]], caps[group[0]])
        assert torch.equal(caps[group[2]], caps[group[0]])
        # ... and then play different commands.
        assert not torch.equal(batch.future_commands[group[1]], batch.future_commands[group[0]])
    assert not torch.equal(caps[batch.groups[0, 0]], caps[batch.groups[1, 0]])


def test_the_ranking_error_ignores_an_error_shared_by_the_group():
    from tensegrity_mpc.model.train import POSITION_SCALE, ranking_error

    true = torch.randn(6, 2, 6, 3, generator=torch.Generator().manual_seed(0))
    groups = torch.tensor([[0, 1, 2], [3, 4, 5]])
    shift = torch.zeros_like(true)
    shift[:3] += torch.tensor([0.1, -0.2, 0.05])  # one bias for the first group's candidates
    shift[3:] -= 0.3
    assert ranking_error(true + shift, true, groups).item() == pytest.approx(0.0, abs=1e-9)
    moved = true.clone()
    moved[1] += 0.01  # one candidate 1 cm off in every coordinate: 2/3 cm from its group
    expected = ((2 / 3) ** 2 + 2 * (1 / 3) ** 2) / 6 * (0.01 / POSITION_SCALE) ** 2
    assert ranking_error(moved, true, groups).item() == pytest.approx(expected, rel=1e-5)


def test_the_ranking_loss_adds_its_weighted_error_to_the_rollout_loss(source: Path, branched: Path):
    from tensegrity_mpc.model.train import ranking_error, rollout_loss

    sampler = _ranking_sampler(source, branched, normalizer_batches=5)
    config = sampler.config
    model, batch = untrained_model_and_batch(sampler, calls=1)
    with torch.no_grad():
        parts: dict[str, float] = {}
        with_ranking = rollout_loss(
            model, batch, 1, config.model_copy(update={"ranking_weight": 3.0}), parts
        )
        without = rollout_loss(model, batch, 1, config.model_copy(update={"ranking_weight": 0.0}))
        output = model.step(batch.state, batch.future_commands[:, :10], batch.environment)
        error = ranking_error(output.end_caps, batch.future_end_caps[:, :10], batch.groups)
    assert error.item() > 0
    assert (with_ranking - without).item() == pytest.approx(3.0 * error.item(), rel=1e-4)
    assert parts["ranking"] == pytest.approx(3.0 * error.item(), rel=1e-6)


def test_a_ranking_loss_without_candidates_is_refused_in_one_line(source: Path, tmp_path: Path):
    config = tmp_path / "train.toml"
    config.write_text("steps = 2\nranking_weight = 1.0\n", encoding="utf-8")
    out = tmp_path / "run"
    result = run_cli("train", str(source), "--config", str(config), "--out", str(out))
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "ranking_weight > 0: the training episodes hold no 8 candidates" in result.stderr
    assert not out.exists()
    config.write_text("ranking_weight = 1.0\nranking_groups = 5\nbatch_size = 32\n", "utf-8")
    result = run_cli("train", str(source), "--config", str(config), "--out", str(out))
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "ranking_groups x ranking_candidates = 40 rows exceed batch_size = 32" in (
        result.stderr + result.stdout
    )


def test_training_with_a_ranking_loss_records_its_share(
    source: Path, branched: Path, tmp_path: Path
):
    config = tmp_path / "train.toml"
    config.write_text(
        "steps = 2\nbatch_size = 4\nvalidate_every = 1\nnormalizer_batches = 1\n"
        "validation_windows = 2\nselection_horizon = 0.2\n"
        "ranking_weight = 2.0\nranking_groups = 1\nranking_candidates = 3\n"
        "[model]\nlatent = 8\nmessage_passing_steps = 1\nhorizon = 5\ncommand_history = 3\n",
        encoding="utf-8",
    )
    out = tmp_path / "run"
    result = run_cli(
        "train", str(source), str(branched), "--config", str(config), "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
    history = json.loads((out / "history.json").read_text())
    assert [record["step"] for record in history] == [1, 2]
    assert all(0 < record["ranking_loss"] < record["loss"] for record in history)
