"""``oracle-hybrid``: hybrid MPPI (Algorithm 1, corridor rolling) with MuJoCo as the model."""

from __future__ import annotations

import math
from pathlib import Path

from conftest import navigate_result, run_cli
from test_corridor_rolling import in_the_passage

from tensegrity_mpc.cli.common import mppi_settings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.sim import TensegritySim


def test_the_oracle_hybrid_rolls_in_the_passage_and_plans_with_mujoco_elsewhere():
    settings = mppi_settings("tuned", samples=4, horizon=1.0)
    course, sim, observation = in_the_passage(math.pi / 2)
    hybrid = build_controller("oracle-hybrid", course, sim, None, 0, settings)
    hybrid.reset(observation)
    assert hybrid.next_commands(observation).mode == "roll_forward", "corridor rolling"
    # At the start, facing along the 0.60 m first leg, where no corridor is: MuJoCo's MPPI.
    course = load_course("narrow_passage")
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    hybrid = build_controller("oracle-hybrid", course, sim, None, 0, settings)
    hybrid.reset(observation)
    decision = hybrid.next_commands(observation)
    assert decision.mode == "oracle-mppi" and decision.solve_time is not None


def test_an_oracle_hybrid_episode_has_no_model_and_reports_in_the_oracle_column(tmp_path: Path):
    out = tmp_path / "episode"
    saved = navigate_result(
        out, "--course", "flat", "--controller", "oracle-hybrid", "--samples", "4",
        "--horizon", "1.0", "--time-limit", "1.0",
    )  # fmt: skip
    assert saved["controller"] == "oracle-hybrid" and saved["model"] is None
    assert saved["mppi_settings"]["preset"] == "tuned", "the hybrid's default preset"
    assert set(saved["mode_counts"]) <= {"oracle-mppi", "cw", "ccw"}
    config = tmp_path / "experiment.toml"
    config.write_text(
        'courses = ["flat"]\ncontrollers = ["hybrid", "oracle-hybrid"]\ntrials = 1\n'
        "time_limit = 0.5\nsamples = 4\nhorizon = 1.0\n"
    )
    experiment = run_cli(
        "experiment", "--config", str(config), "--out", str(tmp_path / "grid"), "--workers", "1"
    )
    assert experiment.returncode == 0, experiment.stderr
    report = run_cli("report", str(tmp_path / "grid"), "--out", str(tmp_path / "report"))
    assert report.returncode == 0, report.stderr
    table = (tmp_path / "report" / "table1.md").read_text()
    assert "MuJoCo-oracle hybrid MPPI (not in the paper)" in table
    # The oracle has no model: its one trial fills the bundled model's column, marked *.
    oracle_row = next(line for line in table.splitlines() if "oracle hybrid" in line)
    assert "*" in oracle_row
    # The hybrid's own options label its settings as they label the GNN hybrid's.
    summary = (tmp_path / "report" / "summary.md").read_text()
    details = next(line for line in summary.splitlines() if "| oracle-hybrid |" in line)
    assert "corridor rolling below 0.45 m" in details and "near-goal patience 20 s" in details
