"""Hybrid MPPI with ``mppi_near_ceilings``: no turn primitive near a ceiling."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.hybrid import HybridController
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.interfaces import Decision
from tensegrity_mpc.sim import TensegritySim


class AlwaysMPPI:
    """A stand-in for the MPPI controller: says it decided, commands nothing."""

    def reset(self, observation) -> None:
        pass

    def observe(self, observation, command) -> None:
        pass

    def next_commands(self, observation) -> Decision:
        return Decision(np.zeros((1, 6)), "mppi")

    def forget_plan(self) -> None:
        pass  # no warm start


def _observation_facing_sideways(x: float):
    """The robot at rest on low_clearance at ``x`` (m), rolling along +-y while the
    cost descends along +x: Algorithm 1 turns there."""
    course = load_course("low_clearance")
    course = course.model_copy(
        update={"start": course.start.model_copy(update={"x": x, "heading": math.pi / 2})}
    )
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    return course, observation


@pytest.mark.parametrize(("x", "near"), [(0.85, True), (0.2, False)])
def test_mppi_decides_near_a_ceiling_where_algorithm_1_would_turn(x, near):
    course, observation = _observation_facing_sideways(x)
    cost_map = CostMap.from_course(course, 0.02)
    heading = geometry.heading_vector(observation.end_caps)
    com = geometry.robot_center_of_mass(observation.end_caps)[:2]
    descent = cost_map.descent_direction(com, 0.3)
    assert abs(float(np.dot(heading, descent))) < math.cos(math.radians(45.0))
    paper = HybridController(AlwaysMPPI(), cost_map, course)
    assert paper.next_commands(observation).mode in ("cw", "ccw")
    guarded = HybridController(AlwaysMPPI(), cost_map, course, mppi_near_ceilings=True)
    assert guarded.near_ceiling(com) is near
    assert (guarded.next_commands(observation).mode == "mppi") is near


def test_the_option_reaches_the_hybrid_and_its_record(tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli(
        "navigate", "--course", "low_clearance", "--controller", "hybrid",
        "--mppi-near-ceilings", "--time-limit", "1", "--no-video", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "result.json").read_text())
    assert summary["mppi_settings"]["mppi_near_ceilings"] is True
    config = tmp_path / "bad.toml"
    config.write_text(
        'courses = ["low_clearance"]\ncontrollers = ["hybrid"]\nmppi_near_ceilings = "often"\n'
    )
    refused = run_cli("experiment", "--config", str(config), "--out", str(tmp_path / "grid"))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "mppi_near_ceilings" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
