"""Hybrid switching (Algorithm 1), the navigation cost, and navigate end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import collection_settings, course_text, run_cli

from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.navigation import (
    Controller,
    Decision,
    MPPISettings,
    NavigationCost,
    StallRecovery,
    turn_choice,
)
from tensegrity_mpc.courses import load_course, parse_course
from tensegrity_mpc.model.dynamics import Prediction
from tensegrity_mpc.sim.simulator import Observation

ALPHA = math.radians(45)


def direction(degrees: float) -> np.ndarray:
    return np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees))])


@pytest.mark.parametrize(
    ("descent_degrees", "expected"),
    [
        (0, "mppi"),  # aligned with the heading
        (40, "mppi"),
        (180, "mppi"),  # aligned with the opposite: roll backward
        (-140, "mppi"),
        (60, "ccw"),  # counter-clockwise of the heading, beyond alpha
        (89, "ccw"),
        (-60, "cw"),
        (-89, "cw"),
        (120, "cw"),  # nearer the opposite direction, clockwise of it
        (-120, "ccw"),
    ],
)
def test_hybrid_switching_follows_algorithm_1(descent_degrees, expected):
    heading = direction(0)
    assert turn_choice(heading, direction(descent_degrees), ALPHA) == expected


def test_switching_is_relative_to_the_heading():
    heading = direction(90)
    assert turn_choice(heading, direction(150), ALPHA) == "ccw"
    assert turn_choice(heading, direction(30), ALPHA) == "cw"
    assert turn_choice(heading, direction(-90), ALPHA) == "mppi"
    assert turn_choice(heading, np.zeros(2), ALPHA) == "mppi"


def test_navigation_cost_prefers_progress_and_rewards_the_goal():
    course = load_course("flat")
    cost_map = CostMap.from_course(course, 0.05)
    cost = NavigationCost(course, cost_map, MPPISettings())
    caps = torch.zeros(3, 4, 6, 3)
    caps[0, :, :, 0] = 0.0  # stays at the start
    caps[1, :, :, 0] = torch.linspace(0.1, 0.5, 4)[:, None]  # moves towards the goal
    caps[2, :, :, 0] = torch.linspace(0.5, 2.0, 4)[:, None]  # reaches it
    values = cost(Prediction(caps, torch.zeros(3, 4, 6)), torch.zeros(3, 4, 6))
    assert values[0] > values[1] > values[2]


def test_navigate_refuses_bad_input(tmp_path: Path):
    def run(*arguments):
        return run_cli("navigate", *arguments)

    unknown = run("--course", "flat", "--controller", "teleport", "--out", str(tmp_path / "a"))
    assert unknown.returncode == 2 and "unknown controller 'teleport'" in unknown.stderr
    walled = tmp_path / "walled.toml"
    # A wall across the whole arena between start and goal.
    walled.write_text(
        course_text(
            boxes='[[boxes]]\nname = "across"\nkind = "wall"\ncenter = [1.0, 0.0, 0.2]\n'
            "half_size = [0.05, 1.3, 0.2]\n"
        )
    )
    blocked = run(
        "--course", str(walled), "--controller", "oracle-mppi", "--out", str(tmp_path / "b")
    )
    assert blocked.returncode == 2
    assert "the goal is unreachable from the start" in blocked.stderr
    assert len(blocked.stderr.strip().splitlines()) == 1
    missing = run(
        "--course",
        "flat",
        "--controller",
        "mppi",
        "--model",
        str(tmp_path / "none.pt"),
        "--out",
        str(tmp_path / "c"),
    )
    assert missing.returncode == 2 and "no such file" in missing.stderr
    period = run(
        "--course",
        "flat",
        "--controller",
        "oracle-mppi",
        "--video",
        "--video-period",
        "0",
        "--out",
        str(tmp_path / "d"),
    )
    assert period.returncode == 2 and "--video-period must be in (0, 60] s" in period.stderr
    assert not (tmp_path / "d").exists()
    horizon = run(
        "--course", "flat", "--controller", "mppi", "--horizon", "0.7", "--out", str(tmp_path / "e")
    )
    assert horizon.returncode == 2
    assert "--horizon: horizon 0.7 s is not a whole number of 0.5 s knots" in horizon.stderr
    assert not (tmp_path / "e").exists()


def test_oracle_mppi_episode_writes_results(tmp_path: Path):
    out = tmp_path / "episode"
    result = run_cli(
        "navigate",
        "--course",
        "flat",
        "--controller",
        "oracle-mppi",
        "--preset",
        "tuned",
        "--time-limit",
        "1.0",
        "--samples",
        "4",
        "--horizon",
        "1.0",
        "--out",
        str(out),
        "--video",
        "--video-period",
        "0.5",
    )
    assert result.returncode == 0, result.stderr
    saved = json.loads((out / "result.json").read_text())
    assert saved["success"] is False and saved["time"] == pytest.approx(1.0)
    assert saved["mode_counts"] == {"oracle-mppi": 100}
    assert saved["mppi_settings"]["horizon"] == 1.0 and saved["mppi_settings"]["samples"] == 4
    assert len(saved["solve_times"]) == 2
    assert "t     0.5 s  distance to goal" in result.stderr, "a log gets progress lines"
    assert (out / "path.png").stat().st_size > 0 and (out / "episode.mp4").stat().st_size > 0
    import imageio

    with imageio.get_reader(out / "episode.mp4") as reader:
        assert reader.count_frames() == 3  # the start, then one per 0.5 s of the 1 s episode


def _deltas():
    from tensegrity_mpc.control.astar import deltas_from_effects
    from tensegrity_mpc.primitives.effects import load_effects_table

    return deltas_from_effects(load_effects_table())


@pytest.mark.parametrize("heuristic", ["wavefront", "reverse"])
def test_astar_finds_a_plan_on_an_open_course(heuristic):
    from tensegrity_mpc.control.astar import AStarPlanner

    course = parse_course(
        course_text(boxes="").replace(
            "bounds = [-1.0, 3.0, -1.0, 1.0]", "bounds = [-0.5, 2.5, -0.8, 0.8]"
        ),
        "open",
    )
    planner = AStarPlanner(course, _deltas(), heuristic=heuristic, timeout=5.0)
    plan, reached = planner.plan((0.0, 0.0, 0.0))
    assert reached and plan and set(plan) <= {"roll_forward", "roll_backward", "cw", "ccw"}
    # Replaying the plan with the planner's deltas ends at the goal.
    pose = (0.0, 0.0, 0.0)
    deltas = {delta.name: delta for delta in _deltas()}
    for name in plan:
        pose = deltas[name].apply(pose)
    assert math.hypot(pose[0] - 2.0, pose[1]) <= 0.3


@pytest.mark.parametrize("heuristic", ["wavefront", "reverse"])
def test_astar_refuses_a_blocked_course(heuristic):
    from tensegrity_mpc.control.astar import AStarPlanner

    course = parse_course(
        course_text(
            boxes='[[boxes]]\nname = "across"\nkind = "wall"\ncenter = [1.0, 0.0, 0.2]\n'
            "half_size = [0.05, 1.3, 0.2]\n"
        ),
        "blocked",
    )
    plan, reached = AStarPlanner(course, _deltas(), heuristic=heuristic, timeout=2.0).plan(
        (0.0, 0.0, 0.0)
    )
    assert not reached and plan == []


@pytest.mark.parametrize("heuristic", ["wavefront", "reverse"])
def test_astar_plans_out_of_a_wall_zone_the_robot_rolled_into(heuristic):
    """The real robot can stop with its CoM inside a wall's footprint-inflated zone, where
    the heuristic is infinite: A* must still plan away from there (it used to return no
    plan, and the controller idled for the rest of the episode: 700-900 s of 1200 s on
    flat_obstacles)."""
    from tensegrity_mpc.control.astar import AStarPlanner

    course = parse_course(
        course_text(
            boxes='[[boxes]]\nname = "side"\nkind = "wall"\ncenter = [0.0, 0.35, 0.2]\n'
            "half_size = [0.6, 0.05, 0.2]\n"
        ),
        "side wall",
    )
    planner = AStarPlanner(course, _deltas(), heuristic=heuristic, timeout=5.0)
    against_the_wall = (0.0, 0.2, math.pi / 2)  # 10 cm from it, heading at it
    assert not math.isfinite(planner.heuristic(against_the_wall)), "the setup: a blocked start"
    plan, reached = planner.plan(against_the_wall)
    assert reached and plan
    deltas = {delta.name: delta for delta in _deltas()}
    assert deltas[plan[0]].apply(against_the_wall)[1] < 0.2, "the first step leaves the wall"


def test_astar_search_budget_is_counted_in_expansions_so_plans_repeat():
    from tensegrity_mpc.control.astar import AStarPlanner

    course = load_course("flat_obstacles")
    start = (course.start.x, course.start.y, course.start.heading)
    planner = AStarPlanner(course, _deltas(), heuristic="wavefront", max_expansions=300)
    first, reached = planner.plan(start)
    assert not reached and first, "a partial plan after the budget"
    assert planner.expansions == 300
    assert planner.plan(start) == (first, False), "the same search gives the same plan"


def test_astar_footprint_respects_ceilings():
    from tensegrity_mpc.control.astar import FootprintChecker

    checker = FootprintChecker(load_course("low_clearance"))
    assert checker.free((0.0, 0.0, 0.0))
    assert not checker.free((1.25, 0.0, 0.0))  # under the hanging block


class ScriptedController(Controller):
    """Returns 0.5 s of zero commands in the scripted mode of each call."""

    name = "scripted"

    def __init__(self, modes: list[str]) -> None:
        self.modes = modes

    def next_commands(self, observation: Observation) -> Decision:
        return Decision(np.zeros((50, 6)), self.modes.pop(0))


def observations(times: np.ndarray, step: float) -> list[Observation]:
    """The robot's end caps moved by ``step`` m along x at each time (s)."""
    shift = np.array([step, 0.0, 0.0])
    return [Observation(t, np.zeros((6, 3)) + k * shift, np.zeros(6)) for k, t in enumerate(times)]


def run_recovery(modes: list[str], step: float) -> tuple[list[str], list[int], int]:
    settings = MPPISettings(stall_time=2.0, stall_distance=0.05, release_time=1.0)
    forgotten = []
    controller = StallRecovery(
        ScriptedController(list(modes)), settings, 0.01, lambda: forgotten.append(1)
    )
    seen, lengths = [], []
    for observation in observations(np.arange(len(modes)) * 0.5, step):
        decision = controller.next_commands(observation)
        seen.append(decision.mode)
        lengths.append(len(decision.commands))
        if decision.mode == "release":
            assert np.all(decision.commands == -1.0), "every cable reeled out"
    assert controller.releases == len(forgotten), "the warm start is forgotten at each release"
    return seen, lengths, controller.releases


def test_stall_recovery_releases_the_cables_after_a_whole_window_without_progress():
    seen, lengths, releases = run_recovery(["mppi"] * 12, step=0.0)
    # Decisions at 0, 0.5, 1, 1.5 s; at 2 s the window [0, 2] is whole: release (1 s,
    # 100 steps); a new window starts at the next MPPI decision (2.5 s): release at 4.5 s.
    assert seen[:5] == ["mppi"] * 4 + ["release"]
    assert lengths[4] == 100 and releases == 2 and seen[9] == "release"


def test_stall_recovery_ignores_progress_and_turns():
    assert run_recovery(["mppi"] * 12, step=0.02)[2] == 0, "2 cm per 0.5 s is progress"
    turning = ["mppi", "cw", "mppi", "mppi"] * 3
    assert run_recovery(turning, step=0.0)[2] == 0, "a turn in every window"


def test_mppi_settings_refuse_a_horizon_that_is_not_whole_knots():
    assert MPPISettings(horizon=4.0).horizon == 4.0
    with pytest.raises(ValueError, match=r"horizon 0\.7 s is not a whole number of 0\.5 s knots"):
        MPPISettings(horizon=0.7)


OPTION_VALUES = {
    "samples": 32,
    "horizon": 3.0,
    "clearance_penalty": 1.5,
    "stall_recovery": 12.0,
    "body_weight": 7.0,
    "heading_weight": 0.25,
    "heading_measure": "angle",
    "heading_terminal_weight": 0.4,
    "heading_off_under_ceilings": True,
    "heading_cosine_under_ceilings": True,
    "heading_on_slopes": "cosine-uphill",
    "heading_cosine_past_climbs": 0.35,
    "footprint_radius": 0.12,
    "noise_correlation": 0.3,
    "temperature": 0.02,
    "solve_iterations": 3,
    "noise_anneal": 0.7,
    "primitive_proposals": True,
    "orientation_tolerance": 20.0,
}


def test_every_settings_source_maps_the_user_options_alike():
    from tensegrity_mpc.cli import mppi_settings
    from tensegrity_mpc.experiments.grid import ExperimentConfig
    from tensegrity_mpc.experiments.loop import collection_mppi_settings

    expected = MPPISettings(
        samples=32,
        horizon=3.0,
        clearance_penalty=1.5,
        stall_time=12.0,
        body_weight=7.0,
        heading_weight=0.25,
        heading_measure="angle",
        heading_terminal_weight=0.4,
        heading_off_under_ceilings=True,
        heading_cosine_under_ceilings=True,
        heading_on_slopes="cosine-uphill",
        heading_cosine_past_climbs=0.35,
        footprint_radius=0.12,
        noise_correlation=0.3,
        temperature=0.02,
        solve_iterations=3,
        noise_anneal=0.7,
        primitive_proposals=True,
        orientation_tolerance=math.radians(20.0),
        preset="paper",
    )
    assert mppi_settings("paper", **OPTION_VALUES) == expected
    experiment = ExperimentConfig(
        courses=["flat_obstacles"], controllers=["hybrid"], preset="paper", **OPTION_VALUES
    )
    assert experiment.mppi_settings() == expected
    collection = collection_settings(
        controller="mppi",
        mppi_preset="paper",
        **{f"mppi_{name}": value for name, value in OPTION_VALUES.items()},
    )
    assert collection_mppi_settings(collection) == expected


def test_the_paper_preset_is_the_settings_before_the_tight_spaces_work():
    """``preset = "paper"`` (and a manifest that names no preset) gives exactly what every
    run before the presets ran with: ``MPPISettings()``'s defaults, the paper's."""
    from tensegrity_mpc.cli import mppi_settings
    from tensegrity_mpc.control.settings import PRESETS, MPPIOptions
    from tensegrity_mpc.experiments.grid import ExperimentConfig
    from tensegrity_mpc.experiments.loop import collection_mppi_settings

    assert MPPIOptions(preset="paper").settings() == MPPISettings()
    assert mppi_settings("paper") == MPPISettings()
    experiment = ExperimentConfig(courses=["flat"], controllers=["mppi"], preset="paper")
    assert experiment.mppi_settings() == MPPISettings()
    old_manifest = collection_settings(controller="mppi")  # no mppi_preset: written before
    assert collection_mppi_settings(old_manifest) == MPPISettings()
    # The plain command takes the tuned preset, and says so in what it records.
    tuned = mppi_settings()
    assert tuned.preset == "tuned"
    assert tuned.clearance_penalty == PRESETS["tuned"]["clearance_penalty"]
    assert tuned.stall_time == PRESETS["tuned"]["stall_recovery"]
    assert tuned != MPPISettings(preset="tuned"), "the tuned preset differs from the paper's"
    # An option given explicitly wins over its preset.
    assert mppi_settings("paper", clearance_penalty=3.0).clearance_penalty == 3.0


@pytest.mark.parametrize(("controller", "limit"), [("hybrid", 1.0), ("astar-reverse", 5.0)])
def test_the_same_seed_gives_the_same_navigation_episode(controller, limit, tmp_path: Path):
    from tensegrity_mpc.control.navigation import MPPISettings
    from tensegrity_mpc.experiments.navigate import run_episode

    runs = [
        run_episode(
            "flat_obstacles",
            controller,
            tmp_path / f"run-{k}",
            seed=3,
            time_limit=limit,
            settings=MPPISettings(samples=4, horizon=1.0),
            primitive_effects="table",
        )
        for k in range(2)
    ]
    assert runs[0]["path"] == runs[1]["path"] and runs[0]["modes"] == runs[1]["modes"]
    assert len(runs[0]["modes"]) == round(100 * limit)


def test_navigate_passes_the_primitive_effects_and_the_start_face(tmp_path: Path):
    out = tmp_path / "astar"
    result = run_cli(
        "navigate", "--course", "flat_obstacles", "--controller", "astar-reverse",
        "--primitive-effects", "table", "--face", "1", "--time-limit", "0.5", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    saved = json.loads((out / "result.json").read_text())
    assert saved["primitive_effects"] == "table" and saved["face"] == 1
    bad = run_cli(
        "navigate", "--course", "flat", "--controller", "mppi", "--face", "6",
        "--out", str(tmp_path / "bad"),
    )  # fmt: skip
    assert bad.returncode == 2 and "--face must be in [0, 6), got 6" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_navigate_records_each_plan_and_how_far_reality_was_from_it(tmp_path: Path):
    from tensegrity_mpc.experiments.navigate import run_episode

    result = run_episode(
        "flat", "mppi", tmp_path / "run", seed=0, time_limit=1.75,
        settings=MPPISettings(samples=8, horizon=1.0),
    )  # fmt: skip
    decisions = result["decisions"]
    assert len(decisions) == len(result["solve_times"]) == 4
    first = decisions[0]
    assert first["mode"] == "mppi" and first["steps"] == 50 and len(first["com"]) == 3
    assert set(first["costs"]) == {"running", "terminal", "goal", "bounds"}
    assert 0.0 <= first["prediction_error"] < 0.2, "a plan of the bundled model, 0.5 s ahead"
    assert decisions[-1]["prediction_error"] is None, "the episode ended at 1.75 s, mid-plan"
    picture = tmp_path / "run" / "diagnostics.png"
    assert picture.read_bytes()[:4] == b"\x89PNG"


def test_the_cost_terms_add_up_to_the_cost():
    course = load_course("flat_obstacles")
    cost_map = CostMap.from_course(course, 0.02, 2.0)
    cost = NavigationCost(course, cost_map, MPPISettings())
    caps = torch.randn(5, 30, 6, 3) * 0.5 + torch.tensor([1.0, 0.0, 0.1])
    prediction = Prediction(caps, torch.zeros(5, 30, 6))
    terms = cost.terms(prediction)
    total = sum(terms.values())
    assert torch.allclose(total, cost(prediction, torch.zeros(5, 30, 6)), atol=1e-5)
