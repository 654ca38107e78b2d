"""The experiment grid (restartable) and Table I with confidence intervals."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.grid import ExperimentConfig, run_experiment, trial_folder
from tensegrity_mpc.report.table import bootstrap_mean_interval, table_rows, wilson_interval

CONFIG = """
courses = ["flat_obstacles", "narrow_passage"]
controllers = ["astar-reverse"]
trials = 2
time_limit = 1.0
primitive_effects = "table"
"""


def test_wilson_interval_known_values():
    assert wilson_interval(0, 30) == pytest.approx((0.0, 0.1135), abs=1e-4)
    assert wilson_interval(30, 30) == pytest.approx((0.8865, 1.0), abs=1e-4)
    assert wilson_interval(15, 30) == pytest.approx((0.3315, 0.6685), abs=1e-4)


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
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace("trials = 2", "trials = 3"))
    with pytest.raises(UserError, match="made by another experiment config"):
        run_experiment(other, out)
    report = subprocess.run(
        [sys.executable, "-m", "tensegrity_mpc", "report", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert report.returncode == 0, report.stderr
    assert "| flat_obstacles | astar-reverse | 2 |" in (out / "table1.md").read_text()
    assert (out / "table1.csv").read_text().startswith("course,controller,trials")


def test_bad_experiment_configs_are_refused(tmp_path: Path):
    config = tmp_path / "bad.toml"
    config.write_text('courses = ["atlantis"]\n')
    with pytest.raises(UserError, match="unknown course 'atlantis'"):
        run_experiment(config, tmp_path / "out")
    config.write_text("trails = 3\n")
    with pytest.raises(UserError, match="field 'trails': unknown key"):
        run_experiment(config, tmp_path / "out")
    assert not (tmp_path / "out").exists()
