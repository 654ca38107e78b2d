"""Hostile input and faults: one clean refusal (exit 2, one line, no traceback) or a run
that works; no code runs from a checkpoint; nothing is written outside the asked folder;
runs resume past damaged files; a diverged simulation is named."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import course_text, run_cli

from tensegrity_mpc.courses import parse_course
from tensegrity_mpc.errors import UserError


def refused(result, message: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr


class RunsCode:
    """Unpickling this runs ``touch MARKER``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_pickled_payload_in_a_checkpoint_never_runs(tmp_path: Path):
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save({"format": "tensegrity-mpc/gnn-checkpoint", "x": RunsCode(marker)}, evil)
    for arguments in (
        ("navigate", "--course", "flat", "--controller", "mppi", "--model", str(evil),
         "--out", str(tmp_path / "nav")),
        ("export-model", str(evil), "--out", str(tmp_path / "slim.pt")),
        ("evaluate-model", "--model", str(evil), "--data", str(tmp_path), "--out",
         str(tmp_path / "eval")),
    ):  # fmt: skip
        refused(run_cli(*arguments), "refused: it holds Python objects")
        assert not marker.exists(), "the payload ran"


def test_a_course_name_never_becomes_a_path_outside_the_folder(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "inner").mkdir()
    course = tmp_path / "inner" / "evil.toml"
    course.write_text(
        course_text(top='name = "../escaped"\ntime_limit = 60.0\nbounds = [-1.0, 3.0, -1.0, 1.0]\n')
    )
    monkeypatch.chdir(tmp_path / "inner")
    refused(run_cli("courses", "show", str(course)), "field 'name'")
    assert not (tmp_path / "escaped.png").exists()


@pytest.mark.parametrize(
    ("section", "text", "message"),
    [
        ("top", 'name = "t"\ntime_limit = inf\nbounds = [-1.0, 3.0, -1.0, 1.0]\n', "finite"),
        ("top", 'name = "t"\ntime_limit = 1e9\nbounds = [-1.0, 3.0, -1.0, 1.0]\n', "86400"),
        ("top", 'name = "t"\ntime_limit = 60.0\nbounds = [-1e308, 3.0, -1.0, 1.0]\n', "100"),
        ("start", "[start]\nx = 0.0\ny = 0.0\nheading = inf\n", "finite"),
        ("boxes", '[[boxes]]\nname = "w"\nkind = "wall"\ncenter = [nan, 0.0, 0.2]\n'
         "half_size = [0.05, 0.3, 0.2]\n", "finite"),
        ("boxes", '[[boxes]]\nname = "a/b"\nkind = "wall"\ncenter = [1.0, 0.0, 0.2]\n'
         "half_size = [0.05, 0.3, 0.2]\n", "field 'boxes.0.name'"),
        ("boxes", '[[boxes]]\nname = "w"\nkind = "wall"\ncenter = [1.0, 0.0, 0.2]\n'
         "half_size = [0.05, 0.3, 1e9]\n", "half_size must be <= 100"),
    ],
)  # fmt: skip
def test_meaningless_numbers_and_names_in_a_course_are_refused(section, text, message):
    with pytest.raises(UserError, match=message):
        parse_course(course_text(**{section: text}), "bad.toml")


def test_too_many_boxes_and_a_too_large_cost_map_are_refused_with_the_limit():
    boxes = "".join(
        f'[[boxes]]\nname = "b{k}"\nkind = "floor"\ncenter = [{-0.9 + 0.001 * k}, 0.9, 0.0]\n'
        "half_size = [0.0005, 0.05, 0.01]\n"
        for k in range(101)
    )
    with pytest.raises(UserError, match="at most 100 items"):
        parse_course(course_text(boxes=boxes), "many.toml")
    from tensegrity_mpc.control.costmap import CostMap

    wide = parse_course(
        course_text(top='name = "w"\ntime_limit = 60.0\nbounds = [-100.0, 100.0, -100.0, 100.0]\n'),
        "wide.toml",
    )
    with pytest.raises(UserError, match=r"more than the 2,000,000 allowed"):
        CostMap.from_course(wide, 0.02)


@pytest.mark.parametrize("seed", ["-1", str(2**32), str(2**70)])
def test_seeds_out_of_range_are_refused_before_anything_is_written(seed: str, tmp_path: Path):
    for arguments in (
        ("navigate", "--course", "flat", "--controller", "mppi", "--seed", seed,
         "--out", str(tmp_path / "nav")),
        ("collect", "--courses", "flat", "--seed", seed, "--episodes", "1",
         "--out", str(tmp_path / "data")),
        ("demo", "--seed", seed, "--out", str(tmp_path / "demo")),
    ):  # fmt: skip
        result = run_cli(*arguments)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert "--seed" in result.stderr
    assert not any(tmp_path.iterdir()), "nothing written"


CEILING = (
    '[[boxes]]\nname = "low_block"\nkind = "ceiling"\ncenter = [0.0, 0.0, 0.175]\n'
    "half_size = [0.25, 1.0, 0.025]\neuler = [0.0, 0.0, 0.0]\n"
)  # underside 0.15 m up, over the default start: lower than the resting robot (0.21 m)


def test_a_start_under_a_ceiling_lower_than_the_robot_is_refused(tmp_path: Path):
    """The robot is placed at rest at the start; under a lower ceiling its rods would pass
    through the block (MuJoCo then pushes them out through it): refused, nothing written."""
    from tensegrity_mpc.sim import TensegritySim

    course = parse_course(course_text(boxes=CEILING), "under.toml")
    with pytest.raises(UserError, match="into ceiling 'low_block'"):
        TensegritySim(course).reset()
    path = tmp_path / "under.toml"
    path.write_text(course_text(boxes=CEILING))
    result = run_cli(
        "collect", "--courses", str(path), "--starts", "course", "--episodes", "1",
        "--duration", "0.5", "--out", str(tmp_path / "data"),
    )  # fmt: skip
    refused(result, "the robot at rest at its start (0, 0) m reaches 0.208 m up, into ceiling")
    assert len(result.stderr.strip().splitlines()) == 1
    assert not list((tmp_path / "data").glob("episode-*")), "no episode written"
    # The same block raised to 0.25 m clears the robot: placed as before.
    higher = CEILING.replace("0.175]", "0.275]")
    TensegritySim(parse_course(course_text(boxes=higher), "over.toml")).reset()


def test_an_output_folder_that_cannot_be_made_fails_before_the_episode(tmp_path: Path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    result = run_cli(
        "navigate", "--course", "flat", "--controller", "astar-reverse",
        "--primitive-effects", "table", "--out", str(blocker / "run"),
    )  # fmt: skip
    refused(result, f"output folder {blocker / 'run'} cannot be created: {blocker} is a file")
    refused(
        run_cli("experiment", "--config", str(tmp_path), "--out", str(tmp_path / "e")),
        "a folder, not a file",
    )


def test_collect_reuses_a_folder_whose_manifest_lists_no_episode(tmp_path: Path):
    from conftest import collection_settings

    from tensegrity_mpc.data.collect import collect
    from tensegrity_mpc.data.manifest import DatasetManifest, read_manifest, write_manifest

    out = tmp_path / "data"
    out.mkdir()
    # What a collection stopped before its first episode left: a manifest, no episodes.
    write_manifest(out, DatasetManifest(settings=collection_settings(seed=5), provenance={}))
    wanted = collection_settings(episodes=1, episode_duration=0.3)
    collect(wanted, out)
    manifest = read_manifest(out)
    assert manifest.settings == wanted and len(manifest.episodes) == 1


def test_a_rerun_without_video_leaves_no_earlier_video_behind(tmp_path: Path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "episode.mp4").write_bytes(b"an earlier run's video")
    result = run_cli(
        "navigate", "--course", "flat", "--controller", "astar-reverse",
        "--primitive-effects", "table", "--time-limit", "0.2", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert (out / "result.json").exists() and not (out / "episode.mp4").exists()


def test_a_truncated_trial_is_rerun_by_experiment_and_named_by_report(tmp_path: Path):
    from tensegrity_mpc.experiments.grid import trial_folder

    config = tmp_path / "experiment.toml"
    config.write_text(
        'courses = ["flat_obstacles"]\ncontrollers = ["astar-reverse"]\ntrials = 2\n'
        'time_limit = 0.3\nprimitive_effects = "table"\n'
    )
    out = tmp_path / "run"
    first = run_cli("experiment", "--config", str(config), "--out", str(out), "--workers", "1")
    assert first.returncode == 0, first.stderr
    damaged = trial_folder(out, "flat_obstacles", "astar-reverse", 1) / "result.json"
    text = damaged.read_text()
    damaged.write_text(text[: len(text) // 2])  # a crash mid-write
    report = run_cli("report", str(out))
    assert report.returncode == 0, report.stderr
    assert "damaged" in report.stderr and str(damaged) in report.stderr
    assert "## Damaged trials" in (out / "report" / "summary.md").read_text()
    again = run_cli("experiment", "--config", str(config), "--out", str(out), "--workers", "1")
    assert again.returncode == 0, again.stderr
    assert "damaged result.json moved to result.json.damaged" in again.stderr
    assert json.loads(damaged.read_text())["end_reason"] == "time limit", "re-run and whole"
    assert (damaged.parent / "result.json.damaged").read_text() == text[: len(text) // 2]


def test_a_damaged_loop_status_is_named(tmp_path: Path):
    from conftest import collection_settings

    from tensegrity_mpc.data.manifest import DatasetManifest, write_manifest
    from tensegrity_mpc.experiments.loop import run_loop

    config = tmp_path / "loop.toml"
    (tmp_path / "held").mkdir()
    write_manifest(
        tmp_path / "held", DatasetManifest(settings=collection_settings(), provenance={})
    )
    out = tmp_path / "run"
    out.mkdir()
    (out / "loop.json").write_text('{"iterations": {"0": ')
    training = Path(__file__).parents[1] / "configs" / "train_iteration0.toml"
    config.write_text(f'training_config = "{training}"\nheldout = "{tmp_path / "held"}"\n')
    with pytest.raises(UserError, match=r"loop status .*loop.json: damaged"):
        run_loop(config, out)


def test_a_diverged_simulation_ends_the_episode_as_unstable(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the warning to MUJOCO_LOG.TXT here
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.experiments.episode import UNSTABLE, drive
    from tensegrity_mpc.interfaces import Decision
    from tensegrity_mpc.sim import TensegritySim

    class Still:
        name = "still"

        def reset(self, observation) -> None: ...

        def next_commands(self, observation) -> Decision:
            return Decision(np.zeros((10, 6)), "still")

        def observe(self, observation, command) -> None: ...

    sim = TensegritySim(load_course("flat"), seed=0, face=0)
    observation = sim.reset()
    assert not sim.unstable
    sim.data.qvel[0] = 1e12  # beyond what MuJoCo accepts: it warns and resets the state
    steps = []
    end = drive(
        sim, Still(), observation, time_up=lambda: len(steps) > 50,
        after_step=lambda *arguments: steps.append(1),
    )  # fmt: skip
    assert sim.unstable and (end.success, end.reason) == (False, UNSTABLE) and not steps


def test_the_report_counts_unstable_trials_apart():
    from tensegrity_mpc.report.table import details_table, table_rows

    trial = {
        "course": "flat", "controller": "mppi", "success": False, "time": 3.0,
        "time_limit": 60.0, "final_distance_to_goal": 1.0, "wall_time": 1.0,
    }  # fmt: skip
    rows = table_rows([dict(trial, end_reason="simulation unstable"), dict(trial)])
    assert rows[0]["unstable"] == 1
    assert details_table(rows).splitlines()[-1].endswith("| 1 |")
