"""The experiment grid (restartable) and Table I with confidence intervals."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import run_cli

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.grid import (
    ExperimentConfig,
    run_experiment,
    run_trial,
    trial_folder,
)
from tensegrity_mpc.report.table import bootstrap_mean_interval, table_rows, wilson_interval

CONFIG = """
courses = ["flat_obstacles", "narrow_passage"]
controllers = ["astar-reverse"]
trials = 2
time_limit = 1.0
primitive_effects = "table"
videos = true
"""


def test_wilson_interval_known_values():
    assert wilson_interval(0, 30) == pytest.approx((0.0, 0.1135), abs=1e-4)
    assert wilson_interval(30, 30) == pytest.approx((0.8865, 1.0), abs=1e-4)
    assert wilson_interval(15, 30) == pytest.approx((0.3315, 0.6685), abs=1e-4)


def test_report_pools_the_seeds_of_one_cell_from_two_runs(tmp_path: Path):
    runs = []
    for name, seed in (("first", 0), ("more", 1)):
        config = tmp_path / f"{name}.toml"
        config.write_text(
            'courses = ["flat_obstacles"]\ncontrollers = ["astar-reverse"]\ntrials = 1\n'
            f'seed = {seed}\ntime_limit = 0.5\nprimitive_effects = "table"\n'
        )
        run_experiment(config, tmp_path / name)
        runs.append(str(tmp_path / name))
    done = run_cli("report", *runs, "--out", str(tmp_path / "pooled"))
    assert done.returncode == 0, done.stderr
    assert (
        "| flat_obstacles | astar-reverse | bundled | 2 | 0 |"
        in (tmp_path / "pooled" / "table1.md").read_text()
    )


def test_one_controller_under_several_settings_gets_a_row_each():
    """An ablation: the same cell under other MPPI settings is a row of its own, named by
    what differs (not refused as a shared cell, not pooled)."""
    from tensegrity_mpc.report.table import markdown_table

    def trial(success: bool, **settings) -> dict:
        base = {"samples": 128, "horizon": 2.0, "clearance_penalty": 2.0, "stall_time": 20.0}
        return {
            "course": "narrow_passage",
            "controller": "hybrid",
            "success": success,
            "time": 300.0,
            "time_limit": 400.0,
            "mppi_settings": {**base, **settings},
        }

    rows = table_rows([trial(True), trial(False), trial(True, body_weight=20.0)])
    assert [(row["trials"], row["successes"]) for row in rows] == [(2, 1), (1, 1)]
    table = markdown_table(rows)
    assert (
        "| Hybrid MPPI (128 samples, horizon 2 s, clearance penalty 2, stall recovery 20 s) |"
        in table
    )
    assert "stall recovery 20 s, body weight 20) | 100 " in table


def test_runs_of_different_checkpoints_are_rows_of_their_own():
    """Two experiments, each with its own `model`, reported together: one row per
    checkpoint, named by it (before, both were `model`: one pooled row, or a refusal
    where their seeds met)."""
    from tensegrity_mpc.report.table import checkpoint_label, result_iteration

    def trial(model: str | None, success: bool) -> dict:
        result = {
            "course": "low_clearance",
            "controller": "hybrid",
            "success": success,
            "time": 100.0,
            "time_limit": 120.0,
            "model_iteration": "model" if model else "bundled",
        }
        return {**result, "model": model} if model else result

    results = [
        trial("/runs/model_explore/best.pt", True),
        trial("/runs/model_plain/best.pt", False),
        trial("/runs/model_plain/best.pt", False),
        trial(None, True),
    ]
    rows = table_rows(results)
    assert [(row["model_iteration"], row["trials"]) for row in rows] == [
        ("model_explore", 1),
        ("model_plain", 2),
        ("bundled", 1),
    ]
    assert checkpoint_label("runs/a/finetune_6000.pt") == "finetune_6000"
    assert result_iteration({"controller": "hybrid", "model_iteration": "iteration-2"}) == (
        "iteration-2"
    )


def test_bootstrap_interval_brackets_the_mean():
    values = [10.0, 12.0, 14.0, 30.0]
    low, high = bootstrap_mean_interval(values)
    assert low < sum(values) / 4 < high
    assert bootstrap_mean_interval([5.0, 5.0]) == (5.0, 5.0)


def test_failures_count_with_the_time_limit():
    results = [
        {"course": "c", "controller": "k", "success": True, "time": 100.0, "time_limit": 600.0},
        {"course": "c", "controller": "k", "success": False, "time": 20.0, "time_limit": 600.0},
    ]
    (row,) = table_rows(results)
    assert row["success_rate"] == 0.5 and row["mean_time"] == 350.0


def test_astar_runs_only_where_the_paper_runs_it():
    config = ExperimentConfig(
        courses=("incline", "low_clearance"), controllers=("hybrid", "astar-wavefront")
    )
    assert config.cells() == [
        ("incline", "hybrid"),
        ("incline", "astar-wavefront"),
        ("low_clearance", "hybrid"),
    ]
    with pytest.raises(ValueError, match="unknown controllers teleport"):
        ExperimentConfig(controllers=("teleport",))


def test_experiment_writes_each_trial_and_restarts_only_missing_ones(tmp_path: Path):
    config = tmp_path / "experiment.toml"
    config.write_text(CONFIG)
    out = tmp_path / "run"
    results = run_experiment(config, out)
    assert len(results) == 2  # narrow_passage has no A* cell
    kept = trial_folder(out, "flat_obstacles", "astar-reverse", 0) / "result.json"
    removed = trial_folder(out, "flat_obstacles", "astar-reverse", 1) / "result.json"
    before = kept.stat().st_mtime_ns
    removed.unlink()
    again = run_experiment(config, out)
    assert len(again) == 2 and removed.exists()
    assert kept.stat().st_mtime_ns == before, "a finished trial is not run again"
    assert json.loads(kept.read_text())["model_iteration"] == "bundled"
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace("trials = 2", "trials = 3"))
    with pytest.raises(UserError, match="made by another experiment config"):
        run_experiment(other, out)
    report = run_cli("report", str(out))
    assert report.returncode == 0, report.stderr
    table = (out / "report" / "table1.md").read_text()
    assert "| A* + reverse motion primitive heuristic | 0 (0-66), n=2 |" in table
    assert "| flat_obstacles | astar-reverse | bundled | 2 | 0 |" in table
    csv = (out / "report" / "table1.csv").read_text()
    assert csv.startswith("course,controller,model_iteration,trials")
    # Every trial, seed by seed, each with its own outcome (the A* trials fail at the limit).
    trials = (out / "report" / "trials.csv").read_text().splitlines()
    assert trials[0].startswith("course,controller,model_iteration,seed,success,time,")
    assert len(trials) == 3
    for seed, line in enumerate(trials[1:]):
        fields = line.split(",")
        assert fields[:5] == ["flat_obstacles", "astar-reverse", "bundled", str(seed), "False"]
        limit = json.loads(
            (trial_folder(out, "flat_obstacles", "astar-reverse", seed) / "result.json").read_text()
        )["time_limit"]
        assert float(fields[5]) == float(fields[6]) == limit
    summary = (out / "report" / "summary.md").read_text()
    assert "run_experiment(" in summary and "mujoco 4.0.1" in summary
    for figure in ("success_per_iteration.png", "paths-flat_obstacles.png"):
        assert (out / "report" / "figures" / figure).read_bytes()[:4] == b"\x89PNG"
    video = "trials/flat_obstacles/astar-reverse/bundled/trial-000/episode.mp4"
    assert (out / video).exists() and not (
        trial_folder(out, "flat_obstacles", "astar-reverse", 1) / "episode.mp4"
    ).exists()
    assert f"[mp4](../{video})" in summary
    travelling = tmp_path / "travelling-report"
    copied = run_cli("report", str(out), "--out", str(travelling), "--copy-videos")
    assert copied.returncode == 0, copied.stderr
    name = "videos/flat_obstacles-astar-reverse-bundled-trial-000.mp4"
    assert (travelling / name).read_bytes() == (out / video).read_bytes()
    travelling_summary = (travelling / "summary.md").read_text()
    assert f"[mp4]({name})" in travelling_summary
    # The summary names the whole report command, options included, to rebuild it exactly.
    assert f"`tensegrity-mpc report {out} --out {travelling} --copy-videos`" in travelling_summary
    evaluation = tmp_path / "evaluation.json"
    errors = {"full": (0.01, 0.02), "edges": (0.03, 0.05)}  # e_pos (m), e_rot (rad)
    evaluation.write_text(
        json.dumps(
            {
                "models": {
                    name: {"courses": {"all": {"e_pos": position, "e_rot": rotation}}}
                    for name, (position, rotation) in errors.items()
                }
            }
        )
    )
    with_ablation = tmp_path / "with-ablation"
    done = run_cli("report", str(out), "--ablation", str(evaluation), "--out", str(with_ablation))
    assert done.returncode == 0, done.stderr
    assert (with_ablation / "figures" / "ablation.png").read_bytes()[:4] == b"\x89PNG"
    ablation_summary = (with_ablation / "summary.md").read_text()
    assert f"`tensegrity-mpc report {out} --ablation {evaluation} --out {with_ablation}`" in (
        ablation_summary
    )


def test_two_processes_share_a_run_folder_without_running_a_trial_twice(tmp_path: Path):
    config = tmp_path / "experiment.toml"
    config.write_text(
        'courses = ["flat_obstacles"]\ncontrollers = ["astar-reverse"]\ntrials = 3\n'
        'time_limit = 0.5\nprimitive_effects = "table"\n'
    )
    out = tmp_path / "run"
    busy = trial_folder(out, "flat_obstacles", "astar-reverse", 1)
    # Another process is running trial 1: it holds the trial's lock (an flock, as a second
    # `tensegrity-mpc experiment` on this folder would) until it is killed.
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path;"
            "from tensegrity_mpc.experiments.grid import claimed_trial\n"
            "with claimed_trial(Path(sys.argv[1])) as claimed:\n"
            "    print(claimed, flush=True); time.sleep(600)",
            str(busy),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "True"
        done = run_cli("experiment", "--config", str(config), "--out", str(out), "--workers", "1")
        assert done.returncode == 0, done.stderr
        assert (
            "2 trials in" in done.stdout
            and "1 left to another process that held them" in done.stdout
        )
        assert not (busy / "result.json").exists(), "a trial another process holds is skipped"
    finally:
        holder.kill()
        holder.wait()
    # Killed, the holder leaves no claim: a restart runs the trial it held.
    again = run_experiment(config, out)
    assert sorted(r["seed"] for r in again) == [0, 1, 2]
    # A trial finished by another process after this one listed the missing trials is read
    # back, not run again.
    finished = trial_folder(out, "flat_obstacles", "astar-reverse", 0) / "result.json"
    before = finished.stat().st_mtime_ns
    settings = ExperimentConfig().mppi_settings()
    kept = run_trial(
        "flat_obstacles",
        "astar-reverse",
        finished.parent,
        "bundled",
        None,
        0,
        0.5,
        settings,
        "table",
    )
    assert kept == json.loads(finished.read_text()) and finished.stat().st_mtime_ns == before


def test_report_merges_experiment_runs_and_refuses_a_shared_cell(tmp_path: Path):
    runs = []
    for name, course, controller in (
        ("a", "flat_obstacles", "astar-reverse"),
        ("b", "incline", "astar-wavefront"),
    ):
        config = tmp_path / f"{name}.toml"
        config.write_text(
            f'courses = ["{course}"]\ncontrollers = ["{controller}"]\ntrials = 1\n'
            'time_limit = 0.5\nprimitive_effects = "table"\n'
        )
        run_experiment(config, tmp_path / name)
        runs.append(str(tmp_path / name))
    merged = tmp_path / "merged"
    done = run_cli("report", *runs, "--out", str(merged))
    assert done.returncode == 0, done.stderr
    table = (merged / "table1.md").read_text()
    assert "| flat_obstacles | astar-reverse | bundled | 1 | 0 |" in table
    assert "| incline | astar-wavefront | bundled | 1 | 0 |" in table
    summary = (merged / "summary.md").read_text()
    assert all(f"## How {run} was produced" in summary for run in runs)
    assert f"`tensegrity-mpc report {runs[0]} {runs[1]} --out {merged}`" in summary
    copy = tmp_path / "a-copy"
    shutil.copytree(runs[0], copy)
    shared = run_cli("report", runs[0], str(copy), "--out", str(tmp_path / "shared"))
    assert shared.returncode != 0
    assert "cell flat_obstacles/astar-reverse/bundled is in both" in shared.stderr
    assert "Traceback" not in shared.stderr and not (tmp_path / "shared").exists()
    twice = run_cli("report", runs[0], runs[0], "--out", str(tmp_path / "twice"))
    assert twice.returncode != 0 and "is given twice" in twice.stderr
    no_out = run_cli("report", *runs)
    assert no_out.returncode != 0 and "several run folders need --out" in no_out.stderr


def test_cycled_start_faces_give_each_trial_its_own_face(tmp_path: Path):
    faces = {}
    for mode in ("seeded", "cycle"):
        config = tmp_path / f"{mode}.toml"
        config.write_text(
            'courses = ["incline"]\ncontrollers = ["astar-wavefront"]\ntrials = 3\n'
            f'time_limit = 0.1\nprimitive_effects = "table"\nstart_faces = "{mode}"\n'
        )
        results = run_experiment(config, tmp_path / mode)
        faces[mode] = [r["face"] for r in sorted(results, key=lambda r: r["seed"])]
    assert faces == {"seeded": [5, 2, 5], "cycle": [0, 1, 2]}
    with pytest.raises(ValueError, match="start_faces"):
        ExperimentConfig(start_faces="random")


def test_experiment_over_loop_iterations_names_each_model(tmp_path: Path):
    from tensegrity_mpc.model.bundled import bundled_model_path

    loop = tmp_path / "loop"
    for k in (0, 1):
        (loop / f"iteration-{k}" / "model").mkdir(parents=True)
        shutil.copy(bundled_model_path(), loop / f"iteration-{k}" / "model" / "best.pt")
    status = {"iterations": {"0": {"trained": True}, "1": {"trained": True}}}
    (loop / "loop.json").write_text(json.dumps(status))
    config = tmp_path / "experiment.toml"
    config.write_text(
        'courses = ["flat_obstacles"]\ncontrollers = ["mppi", "oracle-mppi"]\ntrials = 1\n'
        f'time_limit = 0.5\nsamples = 4\nhorizon = 1.0\nstall_recovery = 30.0\nloop = "{loop}"\n'
        'preset = "tuned"\n'
    )
    results = run_experiment(config, tmp_path / "run")
    labels = sorted((r["controller"], r["model_iteration"]) for r in results)
    assert labels == [("mppi", "iteration-0"), ("mppi", "iteration-1"), ("oracle-mppi", "oracle")]
    settings = {(r["mppi_settings"]["horizon"], r["mppi_settings"]["stall_time"]) for r in results}
    assert settings == {(1.0, 30.0)}, "the config's MPPI settings reach every trial"
    labels = {(row["controller"], row["settings"]) for row in table_rows(results)}
    # The clearance penalty the config leaves out comes from the default preset (tuned).
    expected = "4 samples, horizon 1 s, clearance penalty 2, stall recovery 30 s"
    assert labels == {("mppi", expected), ("oracle-mppi", expected)}
    config.write_text(config.read_text() + "iterations = [2]\n")
    with pytest.raises(UserError, match="no trained model for iteration 2"):
        run_experiment(config, tmp_path / "other")


RAY_CONFIG = """
courses = ["flat_obstacles", "incline"]
controllers = ["astar-reverse"]
trials = 3
time_limit = 3.0
primitive_effects = "table"
"""


def test_experiment_on_ray_killed_midway_restarts_to_every_trial_once(tmp_path: Path):
    config = tmp_path / "experiment.toml"
    config.write_text(RAY_CONFIG)
    out = tmp_path / "run"
    command = [sys.executable, "-m", "tensegrity_mpc", "experiment", "--config", str(config)]
    command += ["--out", str(out), "--workers", "2"]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 240
    while not list(out.glob("trials/*/*/*/trial-*/result.json")):
        assert process.poll() is None and time.monotonic() < deadline, "no trial finished"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)  # the driver and the Ray processes it started
    process.wait()
    finished = len(list(out.glob("trials/*/*/*/trial-*/result.json")))
    assert 1 <= finished < 6, "killed midway"
    restart = subprocess.run(command, capture_output=True, text=True, check=False)
    assert restart.returncode == 0, restart.stderr
    results = [json.loads(p.read_text()) for p in out.glob("trials/*/*/*/trial-*/result.json")]
    cells = sorted((r["course"], r["seed"]) for r in results)
    assert cells == [(c, s) for c in ("flat_obstacles", "incline") for s in range(3)]
    assert "6 trials" in restart.stdout


def test_bad_experiment_configs_are_refused(tmp_path: Path):
    config = tmp_path / "bad.toml"
    config.write_text('courses = ["atlantis"]\n')
    with pytest.raises(UserError, match="unknown course 'atlantis'"):
        run_experiment(config, tmp_path / "out")
    config.write_text("trails = 3\n")
    with pytest.raises(UserError, match="field 'trails': unknown key"):
        run_experiment(config, tmp_path / "out")
    config.write_text("horizon = 0.7\n")
    with pytest.raises(UserError, match=r"horizon 0\.7 s is not a whole number of 0\.5 s knots"):
        run_experiment(config, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_report_draws_a_course_given_as_a_file_and_survives_its_move(tmp_path: Path):
    """Trials on a course file (not a bundled name): the report finds the file again for
    the paths picture (it once failed on ``unknown course``), and if the file has moved
    it still writes every table, with a note for the missing picture."""
    course_file = tmp_path / "my_course.toml"
    course_file.write_text(
        Path(__file__).parents[1].joinpath("configs", "courses", "turn90.toml").read_text()
    )
    config = tmp_path / "experiment.toml"
    config.write_text(
        f'courses = ["{course_file}"]\ncontrollers = ["mppi"]\ntrials = 1\n'
        'time_limit = 0.5\npreset = "tuned"\nsamples = 4\nhorizon = 1.0\n'
    )
    run = tmp_path / "run"
    run_experiment(config, run)
    (result,) = run.glob("trials/*/*/*/trial-000/result.json")
    assert json.loads(result.read_text())["course_file"] == str(course_file.resolve())
    drawn = run_cli("report", str(run), "--out", str(tmp_path / "report"))
    assert drawn.returncode == 0, drawn.stderr
    assert (tmp_path / "report" / "figures" / "paths-turn90.png").is_file()
    course_file.rename(tmp_path / "moved.toml")
    moved = run_cli("report", str(run), "--out", str(tmp_path / "report-moved"))
    assert moved.returncode == 0, moved.stderr
    assert (
        "| turn90 | mppi | bundled | 1 |" in (tmp_path / "report-moved" / "table1.md").read_text()
    )
    summary = (tmp_path / "report-moved" / "summary.md").read_text()
    assert "No path picture for `turn90`: its course file was not found." in summary


def test_a_run_whose_preset_changed_since_is_not_resumed_into_a_mixed_cell(tmp_path: Path):
    """Finished trials recorded before an option joined the tuned preset (no
    ``near_goal_patience`` in their settings: the paper's 0) do not get siblings run with
    the new value; MPPI alone, which ignores the hybrid-only option, resumes."""
    config = tmp_path / "experiment.toml"
    config.write_text(
        'courses = ["flat"]\ncontrollers = ["hybrid", "mppi"]\ntrials = 2\n'
        "time_limit = 0.5\nsamples = 12\nhorizon = 1.0\n"
    )
    out = tmp_path / "run"
    run_experiment(config, out)
    for controller in ("hybrid", "mppi"):
        finished = trial_folder(out, "flat", controller, 0) / "result.json"
        record = json.loads(finished.read_text())
        assert record["mppi_settings"]["near_goal_patience"] == 20.0
        del record["mppi_settings"]["near_goal_patience"]  # as written before the option
        finished.write_text(json.dumps(record))
        (trial_folder(out, "flat", controller, 1) / "result.json").unlink()
    with pytest.raises(UserError, match=r"finished hybrid trials ran with near_goal_patience = 0"):
        run_experiment(config, out)
    assert not (trial_folder(out, "flat", "hybrid", 1) / "result.json").exists()
    mppi_only = tmp_path / "mppi.toml"
    mppi_only.write_text(config.read_text().replace('"hybrid", "mppi"', '"mppi"'))
    (out / "experiment.toml").write_text(mppi_only.read_text())  # the same run, MPPI's cell
    assert len(run_experiment(mppi_only, out)) == 2
