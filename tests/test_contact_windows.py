"""Contact-weighted training windows (issue 19): which windows touch a wall or a ceiling,
how often they are drawn, and episodes that start at the course's own start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import collection_settings, course_text, run_cli

from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.data.collect import collect
from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.model.checkpoint import read_checkpoint
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.contact_windows import (
    obstacle_contact_steps,
    sampling_probabilities,
    windows_in_contact,
)
from tensegrity_mpc.model.train import WindowSampler, train
from tensegrity_mpc.robot import RobotParameters

PARAMS = RobotParameters()
WALL_FACE_X = 0.95  # the near face of conftest's wall (centre x 1.0, half size 0.05)
WALL_EDGE_Y = 0.3


def _wall_course(tmp_path: Path) -> Course:
    path = tmp_path / "wall.toml"
    path.write_text(course_text(), encoding="utf-8")
    return load_course(str(path))


def _far_robot() -> np.ndarray:
    """End caps ``[6, 3]`` of three horizontal rods well away from the wall."""
    caps = np.zeros((6, 3))
    for rod in range(3):
        caps[2 * rod] = [-0.6, -0.165 + 0.1 * rod, 0.1]
        caps[2 * rod + 1] = [-0.6, 0.165 + 0.1 * rod, 0.1]
    return caps


def _contact(caps: np.ndarray, course: Course, margin: float = 0.01) -> bool:
    flags = obstacle_contact_steps(
        caps[None], course, PARAMS.rod_radius, PARAMS.end_cap_radius, margin
    )
    return bool(flags[0])


def test_an_end_cap_near_a_wall_is_contact_and_one_further_off_is_not(tmp_path):
    course = _wall_course(tmp_path)
    caps = _far_robot()
    assert not _contact(caps, course)
    near = caps.copy()
    near[1] = [WALL_FACE_X - PARAMS.end_cap_radius - 0.005, 0.0, 0.1]  # 5 mm off the face
    near[0] = near[1] - [0.33, 0.0, 0.0]
    assert _contact(near, course)
    off = near.copy()
    off[:2, 0] -= 0.01  # now 15 mm off: beyond the 1 cm margin
    assert not _contact(off, course)
    assert _contact(off, course, margin=0.02)


def test_a_rod_passing_a_wall_corner_is_contact_though_its_end_caps_are_far(tmp_path):
    """Only the rod's middle comes near the wall's vertical edge: the capsule search, not
    the end-cap spheres, must find it."""
    course = _wall_course(tmp_path)
    outward = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0)
    along = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    corner = np.array([WALL_FACE_X, WALL_EDGE_Y, 0.2])
    caps = _far_robot()
    for gap, expected in ((0.005, True), (0.02, False)):
        middle = corner + outward * (PARAMS.rod_radius + gap)
        caps[0] = middle - 0.165 * along
        caps[1] = middle + 0.165 * along
        assert _contact(caps, course) is expected
    # The end caps themselves are more than 10 cm from the wall.
    for cap in caps[:2]:
        outside = np.maximum(np.abs(cap[:2] - [1.0, 0.0]) - [0.05, 0.3], 0.0)
        assert np.linalg.norm(outside) - PARAMS.end_cap_radius > 0.1


def test_the_ground_and_a_course_without_walls_give_no_contact():
    caps = _far_robot()
    caps[:, 2] = PARAMS.end_cap_radius  # resting on the ground
    assert not _contact(caps, load_course("flat"))


def test_windows_in_contact_cover_their_start_and_future():
    flags = [np.array([0, 0, 0, 1, 0, 0, 0, 0], dtype=bool), np.zeros(8, dtype=bool)]
    index = np.array([[0, 0], [0, 1], [0, 3], [0, 4], [1, 2]])
    # Window (episode, t) with 2 steps covers observations t, t + 1, t + 2.
    assert windows_in_contact(flags, index, 2).tolist() == [False, True, True, False, False]
    probabilities = sampling_probabilities(np.array([True, False, False]), 4.0)
    assert probabilities == pytest.approx([4 / 6, 1 / 6, 1 / 6])


@pytest.fixture(scope="module")
def wall_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("contact") / "data"
    collect(collection_settings(courses=["flat_obstacles"], seed=5, episode_duration=3.0), out)
    return out


def _sampler(dataset: Path, weight: float) -> WindowSampler:
    data = TrajectoryDataset([dataset])
    config = TrainConfig(contact_weight=weight, batch_size=512)
    return WindowSampler(data, list(range(len(data.episodes))), config, PARAMS, 8)


def test_weighted_draws_favour_windows_in_contact_and_weight_one_keeps_the_old_draws(
    wall_dataset,
):
    # Weight 1 keeps the uniform draws (rng.integers) of every run before contact weights.
    assert _sampler(wall_dataset, 1.0).probabilities(40) is None
    weighted = _sampler(wall_dataset, 1000.0)
    # Mark a known third of the observations as touching, whatever the episodes did.
    flags = [np.arange(len(e.end_caps)) % 3 == 0 for e in weighted.dataset.episodes]
    weighted._contact_flags = flags
    index = weighted.index(1)
    in_contact = windows_in_contact(flags, index, 1)
    share = in_contact.mean()
    assert 0.5 < share < 0.8  # windows of 1 step: two of three cover a flagged observation
    draws = np.random.default_rng(1).choice(len(index), size=4000, p=weighted.probabilities(1))
    assert in_contact[draws].mean() > 0.99


def test_training_with_contact_weights_records_the_share(wall_dataset, tmp_path):
    config = TrainConfig.model_validate(
        dict(
            model={"latent": 8, "message_passing_steps": 1, "horizon": 5, "command_history": 3},
            steps=2,
            batch_size=4,
            validate_every=2,
            normalizer_batches=1,
            validation_windows=2,
            selection_horizon=0.2,
            validation_fraction=0.5,
            curriculum=[{"until_step": 100, "calls": 1}],
            contact_weight=8.0,
        )
    )
    summary = train([wall_dataset], config, tmp_path / "run")
    windows = summary["contact_windows"]
    assert windows["weight"] == 8.0 and 0.0 <= windows["share_in_contact"] <= 1.0
    assert windows["share_drawn"] >= windows["share_in_contact"]
    payload = read_checkpoint(tmp_path / "run" / "latest.pt")
    assert payload["contact_windows"] == windows
    assert payload["train_config"]["contact_weight"] == 8.0


def test_contact_weight_on_the_command_line(wall_dataset, tmp_path):
    config = tmp_path / "train.toml"
    config.write_text(
        "steps = 2\nbatch_size = 4\nvalidate_every = 2\nnormalizer_batches = 1\n"
        "validation_windows = 2\nselection_horizon = 0.2\nvalidation_fraction = 0.5\n"
        "[model]\nlatent = 8\nmessage_passing_steps = 1\nhorizon = 5\ncommand_history = 3\n"
        "[[curriculum]]\nuntil_step = 100\ncalls = 1\n",
        encoding="utf-8",
    )
    out = tmp_path / "run"
    arguments = ["train", str(wall_dataset), "--config", str(config), "--out"]
    result = run_cli(*arguments, str(out), "--contact-weight", "4")
    assert result.returncode == 0, result.stderr
    assert "training windows touch a wall or a ceiling; weighted 4 x" in result.stdout
    refused = run_cli(*arguments, str(tmp_path / "other"), "--contact-weight", "0.5")
    assert refused.returncode != 0 and "Traceback" not in refused.stderr
    assert not (tmp_path / "other").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("contact_weight = 0.0\n", encoding="utf-8")
    refused = run_cli(
        "train", str(wall_dataset), "--config", str(bad), "--out", str(tmp_path / "b")
    )
    assert refused.returncode != 0 and "contact_weight" in refused.stderr + refused.stdout
    assert len((refused.stderr + refused.stdout).strip().splitlines()) == 1


def test_collection_from_the_course_start(tmp_path):
    out = tmp_path / "data"
    collect(
        collection_settings(courses=["low_clearance"], episodes=1, starts="course"),
        out,
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["starts"] == "course"
    episode = TrajectoryDataset([out]).episodes[0]
    course = load_course("low_clearance")
    centre = episode.end_caps[0].mean(axis=0)
    assert np.hypot(centre[0] - course.start.x, centre[1] - course.start.y) < 0.05
    assert episode.course["start"] == course.model_dump()["start"]


def test_a_bad_starts_value_is_refused_in_one_line(tmp_path):
    result = run_cli(
        "collect", "--courses", "flat", "--episodes", "1", "--duration", "1",
        "--starts", "somewhere", "--out", str(tmp_path / "data"),
    )  # fmt: skip
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "starts" in result.stderr + result.stdout
    assert not (tmp_path / "data").exists()


def test_old_manifests_read_as_starts_anywhere():
    settings = collection_settings()
    data = settings.model_dump()
    data.pop("starts")
    assert type(settings).model_validate(data).starts == "anywhere"
