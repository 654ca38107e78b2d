"""Datasets: collection, manifest, replay, determinism, resume after a kill, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import collection_settings, run_cli

from tensegrity_mpc.data.collect import collect, replay_episode
from tensegrity_mpc.data.episode import CorruptEpisodeError, load_episode
from tensegrity_mpc.data.manifest import read_manifest
from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.errors import UserError


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "iteration0"
    collect(collection_settings(), out)
    return out


def test_manifest_says_what_produced_the_data(dataset: Path):
    manifest = read_manifest(dataset)
    assert manifest.settings.controller == "primitives" and manifest.settings.model is None
    assert manifest.provenance["package_version"] == "0.1.0"
    assert manifest.provenance["git_commit"]
    assert manifest.provenance["robot_parameters"]["rod_length"] == 0.33
    assert [e.index for e in manifest.episodes] == [0, 1]
    assert [e.course for e in manifest.episodes] == ["flat", "incline_random"]
    for entry in manifest.episodes:
        assert entry.steps == 200 and entry.sim_time == pytest.approx(2.0)
        assert (dataset / entry.file).stat().st_size == entry.bytes


def test_episode_records_observations_state_commands_and_modes(dataset: Path):
    episode = load_episode(dataset / "episode-000001.npz")
    steps = episode.steps
    assert episode["end_caps"].shape == (steps + 1, 6, 3)
    assert episode["rest_lengths"].shape == (steps + 1, 6)
    assert episode["commands"].shape == (steps, 6)
    assert episode["physics_state"].shape[0] == steps + 1
    np.testing.assert_allclose(np.diff(episode["time"]), 0.01, atol=1e-9)
    # Observation noise is in the observations, not in the true values.
    noise = episode["end_caps"] - episode["true_end_caps"]
    assert 0.0005 < noise.std() < 0.0015
    assert set(episode.mode_names) <= {"random", "roll_forward", "roll_backward", "cw", "ccw"}
    assert episode.metadata["course"]["name"] == "incline_random"


def test_replay_reproduces_the_recorded_trajectory(dataset: Path):
    for name in ("episode-000000.npz", "episode-000001.npz"):
        assert replay_episode(dataset / name) <= 1e-10


def test_the_same_settings_give_the_same_episodes(dataset: Path, tmp_path: Path):
    again = tmp_path / "again"
    collect(collection_settings(episodes=1), again)  # episode 0 of a shorter run: the same episode
    first = load_episode(dataset / "episode-000000.npz")
    second = load_episode(again / "episode-000000.npz")
    for key in ("end_caps", "commands", "physics_state"):
        np.testing.assert_array_equal(first[key], second[key])


def test_a_killed_collection_resumes_without_loss_or_duplicates(tmp_path: Path):
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "tensegrity_mpc",
        "collect",
        "--courses",
        "flat",
        "--episodes",
        "4",
        "--duration",
        "3",
        "--seed",
        "5",
        "--out",
        str(out),
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # 7 s idle; the deadline is generous so that a loaded machine (a niced test run beside
    # experiments took over 120 s) waits for the first episode instead of failing.
    deadline = time.monotonic() + 600
    manifest = out / "manifest.json"
    while not (manifest.exists() and json.loads(manifest.read_text())["episodes"]):
        assert process.poll() is None, "the collection ended before it was killed"
        assert time.monotonic() < deadline, "no episode finished within 600 s"
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    partial = read_manifest(out)
    assert 1 <= len(partial.episodes) < 4, "killed midway"
    finished = subprocess.run(command, capture_output=True, text=True, check=False)
    assert finished.returncode == 0, finished.stderr
    manifest = read_manifest(out)
    assert [e.index for e in manifest.episodes] == [0, 1, 2, 3]
    assert sorted(p.name for p in out.glob("episode-*.npz")) == [
        f"episode-{i:06d}.npz" for i in range(4)
    ]
    assert not list(out.glob(".*partial*"))
    # The resumed dataset equals one collected without interruption.
    reference = tmp_path / "reference"
    collect(
        collection_settings(
            courses=["flat"],
            episodes=4,
            episode_duration=3.0,
            seed=5,
            end_cap_noise=0.0,
            rest_length_noise=0.0,
        ),
        reference,
    )
    for index in range(4):
        name = f"episode-{index:06d}.npz"
        np.testing.assert_array_equal(
            load_episode(out / name)["end_caps"], load_episode(reference / name)["end_caps"]
        )


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--courses", "atlantis"], "error: unknown course 'atlantis'; known courses: flat"),
        (["--courses", "obstacle_course_3d"], "kept out of training data"),
        (["--courses", "flat", "--controller", "magic"], "unknown controller 'magic'"),
        (["--courses", "flat", "--episodes", "0"], "--episodes must be > 0, got 0"),
        (["--courses", "flat", "--episodes", "-3"], "--episodes must be > 0, got -3"),
        (["--courses", "flat", "--horizon", "1.3"], "--horizon: horizon 1.3 s is not a whole"),
    ],
)
def test_collect_refuses_bad_arguments_in_one_line(arguments, message, tmp_path: Path):
    result = run_cli("collect", *arguments, "--out", str(tmp_path / "new"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / "new").exists()


def test_collect_refuses_a_file_or_another_dataset(dataset: Path, tmp_path: Path):
    a_file = tmp_path / "file"
    a_file.write_text("mine")
    result = run_cli("collect", "--courses", "flat", "--out", str(a_file))
    assert result.returncode == 2 and "is a file" in result.stderr
    assert a_file.read_text() == "mine"
    before = sorted((p.name, p.stat().st_mtime_ns) for p in dataset.iterdir())
    result = run_cli("collect", "--courses", "flat", "--episodes", "3", "--out", str(dataset))
    assert result.returncode == 2
    assert "holds another dataset (different courses, episodes" in result.stderr
    assert sorted((p.name, p.stat().st_mtime_ns) for p in dataset.iterdir()) == before


def test_a_primitive_dataset_of_the_paper_preset_resumes_under_the_tuned_default(
    dataset: Path, tmp_path: Path
):
    """The fixture's manifest names the paper's MPPI options (as every manifest written
    before the presets does); primitive episodes run no MPPI, so the plain command, whose
    preset is tuned, resumes it instead of calling it another dataset."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    assert read_manifest(copy).settings.mppi_preset == "paper"
    before = sorted((p.name, p.stat().st_mtime_ns) for p in copy.iterdir() if p.suffix == ".npz")
    result = run_cli(
        "collect",
        "--courses",
        "flat",
        "incline_random",
        "--episodes",
        "2",
        "--duration",
        "2",
        "--end-cap-noise",
        "0.001",
        "--rest-length-noise",
        "0.0005",
        "--out",
        str(copy),
    )
    assert result.returncode == 0, result.stderr
    after = sorted((p.name, p.stat().st_mtime_ns) for p in copy.iterdir() if p.suffix == ".npz")
    assert after == before, "nothing re-recorded"
    # An MPPI-driven dataset's options do decide its episodes: there a preset counts.
    mppi = collection_settings(controller="mppi", mppi_preset="paper")
    tuned = collection_settings(controller="mppi", mppi_preset="tuned")
    from tensegrity_mpc.data.collect import deciding

    assert deciding(mppi) != deciding(tuned)


def test_a_corrupt_episode_is_named_and_skipped_only_when_asked(dataset: Path, tmp_path: Path):
    copy = tmp_path / "copy"
    copy.mkdir()
    for path in dataset.iterdir():
        (copy / path.name).write_bytes(path.read_bytes())
    broken = copy / "episode-000001.npz"
    broken.write_bytes(broken.read_bytes()[:1000])
    with pytest.raises(CorruptEpisodeError, match=r"episode-000001\.npz: unreadable"):
        load_episode(broken)
    with pytest.raises(UserError, match=r"episode-000001\.npz.*--skip-corrupt"):
        TrajectoryDataset([copy])
    loaded = TrajectoryDataset([copy], skip_corrupt=True)
    assert len(loaded.episodes) == 1 and loaded.skipped == [str(broken)]
    # Resuming a collection over it stops too, unless asked to re-record.
    with pytest.raises(UserError, match="--skip-corrupt"):
        collect(collection_settings(), copy)
    collect(collection_settings(), copy, rerecord_corrupt=True)
    np.testing.assert_array_equal(
        load_episode(broken)["end_caps"], load_episode(dataset / broken.name)["end_caps"]
    )


def test_a_folder_without_manifest_is_not_a_dataset(tmp_path: Path):
    with pytest.raises(UserError, match=r"no manifest\.json"):
        TrajectoryDataset([tmp_path])


def test_training_windows_and_split_by_episode(dataset: Path):
    data = TrajectoryDataset([dataset])
    training, validation = data.split(validation_fraction=0.5, seed=0)
    assert sorted(training + validation) == [0, 1] and not set(training) & set(validation)
    index = data.window_index(training, history=4, horizon=10)
    assert len(index) == 200 - 4 + 1 - 10 + 1
    batch = data.batch(index[:2], history=4, horizon=10)
    assert batch["history_end_caps"].shape == (2, 4, 6, 3)
    assert batch["future_end_caps"].shape == (2, 10, 6, 3)
    assert batch["future_commands"].shape == (2, 10, 6)
    episode = data.episodes[training[0]]
    t = int(index[0, 1])
    np.testing.assert_array_equal(batch["future_end_caps"][0, 0], episode.end_caps[t + 1])
    np.testing.assert_array_equal(batch["history_end_caps"][0, -1], episode.end_caps[t])
    np.testing.assert_array_equal(batch["future_commands"][0, 0], episode.commands[t])
    # The first window's command history starts before the episode: zero padded.
    np.testing.assert_array_equal(batch["history_commands"][0, 0], np.zeros(6))
    np.testing.assert_array_equal(batch["history_commands"][0, -1], episode.commands[t - 1])


def test_a_tuned_manifest_from_before_an_option_existed_reads_the_papers_value(
    dataset: Path, tmp_path: Path
):
    """The tuned preset has since gained corridor rolling (0.45 m); a manifest written
    with ``mppi_preset = "tuned"`` before ``mppi_corridor_width`` existed recorded
    episodes without it, so it reads 0, not the preset's value now."""
    copy = tmp_path / "old"
    copy.mkdir()
    for path in dataset.iterdir():
        (copy / path.name).write_bytes(path.read_bytes())
    data = json.loads((copy / "manifest.json").read_text())
    data["settings"]["mppi_preset"] = "tuned"
    data["settings"]["mppi_clearance_penalty"] = 2.0
    del data["settings"]["mppi_corridor_width"]
    (copy / "manifest.json").write_text(json.dumps(data))
    settings = read_manifest(copy).settings
    assert settings.mppi_corridor_width == 0.0
    assert settings.mppi_clearance_penalty == 2.0, "what the file says stays"


def test_primitive_collection_plays_the_chosen_gaits_and_they_decide_the_dataset():
    from tensegrity_mpc.data.collect import deciding, record_episode

    bundled = collection_settings(courses=["flat"], episode_duration=6.0)
    hill = collection_settings(courses=["flat"], episode_duration=6.0, mppi_gaits="hill")
    assert deciding(bundled) != deciding(hill)
    first, _ = record_episode(bundled, 0)
    second, _ = record_episode(hill, 0)
    assert set(first.mode_names) - {"random"}, "the episode plays a primitive"
    assert not np.array_equal(first.arrays["commands"], second.arrays["commands"])
