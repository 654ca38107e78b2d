"""The planner interface: contracts, the controller registry, the one episode loop, the
layering, and episodes unchanged by the reorganisation.

The reference episodes in ``tests/data/reference_episodes.json`` were first recorded with
the code before the planner interface existed (commit 830d386); re-record them only for a
deliberate change of behaviour (e.g. a new bundled model), with ``python
tests/test_architecture.py --record``. They are kept per CPU kind (``cpu_key``): PyTorch's
AVX2 and AVX-512 kernels round differently, and a closed-loop MPPI episode amplifies the
last bits (measured: the hybrid case 4 mm apart within 12 s on an AMD AVX2 CPU against
its Intel AVX-512 recording, MuJoCo's oracle case identical). On a CPU kind with no
recording the cases are skipped, saying so. Each recording names the bundled model it was
made with (its SHA-256): where the bundled model has changed since, the cases that run the
GNN are skipped on that CPU kind, saying so, until it is re-recorded there; the others
still run.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tensegrity_mpc.control.settings import MPPIOptions, MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.interfaces import (
    BatchedDynamics,
    Controller,
    Decision,
    Observation,
    ObservationHistory,
    Prediction,
)

REFERENCE = Path(__file__).parent / "data" / "reference_episodes.json"
#: The short episodes compared: every kind of decision (MPPI, turning primitives, stall
#: releases, A* primitives, MuJoCo-oracle MPPI) is in at least one of them.
REFERENCE_CASES = {
    "hybrid": dict(
        course_name="flat_obstacles",
        controller_name="hybrid",
        seed=3,
        time_limit=12.0,
        settings=MPPISettings(samples=32, horizon=1.0, clearance_penalty=2.0, stall_time=1.0),
    ),
    "mppi": dict(
        course_name="flat_obstacles",
        controller_name="mppi",
        seed=1,
        time_limit=4.0,
        settings=MPPISettings(samples=32, horizon=1.0),
    ),
    "astar-reverse": dict(
        course_name="flat_obstacles",
        controller_name="astar-reverse",
        seed=0,
        time_limit=8.0,
        primitive_effects="table",
    ),
    "oracle-mppi": dict(
        course_name="low_clearance",
        controller_name="oracle-mppi",
        seed=0,
        time_limit=1.5,
        settings=MPPISettings(samples=16, horizon=1.0),
    ),
}
#: The cases whose controller runs the bundled GNN (the others plan with MuJoCo or a table).
GNN_CASES = {"hybrid", "mppi"}
PATH_EVERY = 5  # every 5th CoM point of the path is stored (and the last)


def cpu_key() -> str:
    """The CPU kind a recording holds for: its vendor and the SIMD level of PyTorch's
    kernels here (e.g. ``AuthenticAMD AVX2``)."""
    vendor = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("vendor_id"):
                vendor = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{vendor} {torch.backends.cpu.get_cpu_capability()}"


def recorded_episodes() -> tuple[dict, str | None]:
    """The reference episodes recorded on this CPU kind (name -> record; maybe empty) and
    the SHA-256 of the bundled model they were recorded with (None without a recording)."""
    stored = json.loads(REFERENCE.read_text())
    recording = stored["recordings"].get(cpu_key(), {})
    return recording.get("episodes", {}), recording.get("bundled_model_sha256")


def bundled_model_sha256() -> str:
    """The SHA-256 of the bundled model's file, as the recordings name it."""
    from tensegrity_mpc.model.bundled import bundled_model_path

    return hashlib.sha256(bundled_model_path().read_bytes()).hexdigest()


SUMMARY_KEYS = ("face", "success", "end_reason", "time", "mode_counts", "stall_releases")


def run_reference(name: str, out: Path) -> dict:
    from tensegrity_mpc.experiments.navigate import run_episode

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as recorded
    try:
        return run_episode(out=out, **REFERENCE_CASES[name])
    finally:
        torch.set_num_threads(threads)


def stored_path(path: list) -> list:
    return path[::PATH_EVERY] + ([path[-1]] if (len(path) - 1) % PATH_EVERY else [])


@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_episodes_are_the_same_as_before_the_planner_interface(name: str, tmp_path: Path):
    recorded_here, recorded_model = recorded_episodes()
    if name not in recorded_here:
        pytest.skip(f"no {name} reference episode recorded on a {cpu_key()} CPU")
    if name in GNN_CASES and recorded_model != bundled_model_sha256():
        pytest.skip(
            f"the {name} reference episode on a {cpu_key()} CPU was recorded with another "
            "bundled model: re-record it there (python tests/test_architecture.py --record)"
        )
    expected = recorded_here[name]
    result = run_reference(name, tmp_path / name)
    assert {key: result[key] for key in SUMMARY_KEYS} == {
        key: expected[key] for key in SUMMARY_KEYS
    }
    assert len(result["path"]) == expected["path_points"]
    path, recorded = np.array(stored_path(result["path"])), np.array(expected["path"])
    assert path.shape == recorded.shape
    # Recorded bit for bit on this machine; the tolerance allows another CPU's last bits.
    assert np.max(np.abs(path - recorded)) < 1e-9


def test_the_astar_planner_loads_neither_torch_nor_mujoco():
    code = (
        "import sys, tensegrity_mpc.control.astar; "
        "print(sorted({'torch', 'mujoco'} & set(sys.modules)))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"


def test_every_registered_controller_meets_the_controller_contract():
    from tensegrity_mpc.experiments.controllers import CONTROLLERS, build_controller
    from tensegrity_mpc.sim import TensegritySim

    course = load_course("flat_obstacles")
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    settings = MPPISettings(samples=4, horizon=1.0)
    assert set(CONTROLLERS) == {"hybrid", "mppi", "astar-wavefront", "astar-reverse",
                                "oracle-mppi", "oracle-hybrid"}  # fmt: skip
    for name in CONTROLLERS:
        if name == "astar-wavefront":
            continue  # its deltas are measured with the GNN (80 s); astar-reverse shares all else
        controller = build_controller(name, course, sim, None, 0, settings, "table")
        assert isinstance(controller, Controller), name
        controller.reset(observation)
        decision = controller.next_commands(observation)
        assert isinstance(decision, Decision) and decision.commands.shape[1:] == (6,)
        assert np.all(np.abs(decision.commands) <= 1.0)


def test_the_gnn_and_the_oracle_are_batched_dynamics():
    from tensegrity_mpc.model.bundled import bundled_model_path
    from tensegrity_mpc.model.checkpoint import load_model
    from tensegrity_mpc.model.dynamics import GNNDynamics
    from tensegrity_mpc.sim import TensegritySim
    from tensegrity_mpc.sim.oracle import OracleDynamics

    course = load_course("flat")
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    model, _ = load_model(bundled_model_path())
    for dynamics in (GNNDynamics(model, course, samples=3), OracleDynamics(sim, threads=1)):
        assert isinstance(dynamics, BatchedDynamics)
        history = ObservationHistory(dynamics.command_history)
        history.reset(observation)
        with torch.no_grad():
            prediction = dynamics.rollout(dynamics.belief(history), torch.zeros(3, 20, 6))
        assert isinstance(prediction, Prediction)
        assert prediction.end_caps.shape == (3, 20, 6, 3)
        assert prediction.rest_lengths.shape == (3, 20, 6)
        # At rest under zero commands the robot stays where it was, in either model.
        drift = (prediction.end_caps[:, -1] - torch.as_tensor(observation.end_caps)).abs()
        assert float(drift.max()) < 0.01


class PointMass:
    """A user's own dynamics: the robot is a point that moves along x at 0.1 m/s per unit
    of the mean command (every end cap with it). ``BatchedDynamics`` by shape alone."""

    command_history = 0
    control_period = 0.01

    def belief(self, history: ObservationHistory) -> torch.Tensor:
        return torch.as_tensor(history.observations[-1].end_caps, dtype=torch.float32)

    def rollout(self, belief: torch.Tensor, controls: torch.Tensor) -> Prediction:
        speed = 0.1 * controls.mean(dim=-1)  # [M, T] m/s along x
        x = torch.cumsum(speed * self.control_period, dim=1)
        shift = torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], dim=-1)
        end_caps = belief[None, None] + shift[:, :, None, :]
        return Prediction(end_caps, torch.zeros(*controls.shape[:2], 6))


def test_the_mppi_controller_plans_with_any_batched_dynamics():
    """The navigation MPPI knows no model: with a point mass it pushes towards the goal."""
    from tensegrity_mpc.control.mppi_controller import MPPIController

    course = load_course("flat")  # the goal lies along +x from the start
    assert course.goal.x > course.start.x
    start = np.array([course.start.x, course.start.y, 0.1])
    observation = Observation(0.0, np.tile(start, (6, 1)), np.zeros(6))
    controller = MPPIController(course, PointMass(), MPPISettings(samples=64, horizon=1.0))
    controller.reset(observation)
    decision = controller.next_commands(observation)
    assert decision.mode == "mppi" and decision.commands.shape == (50, 6)
    assert decision.commands.mean() > 0.3, "the plan drives the point towards the goal"


class Scripted:
    """Zero commands in decisions of 0.5 s (the ``Controller`` contract by shape)."""

    name = "scripted"

    def __init__(self) -> None:
        self.observed = 0

    def reset(self, observation: Observation) -> None:
        self.observed = 0

    def next_commands(self, observation: Observation) -> Decision:
        return Decision(np.zeros((50, 6)), "scripted")

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.observed += 1


def test_the_episode_loop_ends_at_the_time_limit_the_goal_or_the_bounds():
    from tensegrity_mpc.experiments.episode import GOAL_REACHED, LEFT_BOUNDS, TIME_LIMIT, drive
    from tensegrity_mpc.sim import TensegritySim

    course = load_course("flat")
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    controller, decisions, steps = Scripted(), [], []
    end = drive(
        sim,
        controller,
        observation,
        time_up=lambda: len(steps) >= 120,
        on_decision=decisions.append,
        before_step=lambda command, decision: steps.append(command),
    )
    assert (end.success, end.reason) == (False, TIME_LIMIT)
    assert len(steps) == 120 == controller.observed and len(decisions) == 3

    at_goal = course.model_copy(update={"goal": course.goal.model_copy(update={
        "x": course.start.x, "y": course.start.y})})  # fmt: skip
    sim = TensegritySim(at_goal, seed=0, face=0)
    end = drive(sim, Scripted(), sim.reset(), time_up=lambda: False)
    assert (end.success, end.reason) == (True, GOAL_REACHED)

    # Bounds that the robot is already outside (a course would refuse them: set after).
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    x, y = course.start.x, course.start.y
    sim.course = course.model_copy(update={"bounds": (x + 1.0, x + 2.0, y - 0.5, y + 0.5)})
    end = drive(sim, Scripted(), observation, time_up=lambda: False)
    assert (end.success, end.reason) == (False, LEFT_BOUNDS)


def test_moved_names_still_import_from_where_users_found_them():
    import tensegrity_mpc.control.navigation as navigation
    import tensegrity_mpc.experiments.controllers as controllers
    import tensegrity_mpc.experiments.navigate as navigate
    import tensegrity_mpc.primitives.effect_table as effect_table
    import tensegrity_mpc.primitives.effects as effects
    from tensegrity_mpc import interfaces
    from tensegrity_mpc.control import base, hybrid, mppi_controller, recovery, settings
    from tensegrity_mpc.model import dynamics
    from tensegrity_mpc.sim import Observation as SimObservation
    from tensegrity_mpc.sim import simulator

    assert navigation.MPPISettings is settings.MPPISettings
    assert navigation.HybridController is hybrid.HybridController
    assert navigation.StallRecovery is recovery.StallRecovery
    assert navigation.MPPIController is mppi_controller.MPPIController
    assert navigation.Controller is base.BaseController
    assert navigation.Decision is interfaces.Decision
    assert SimObservation is simulator.Observation is interfaces.Observation
    assert dynamics.Prediction is interfaces.Prediction
    assert effects.EffectStatistics is effect_table.EffectStatistics
    assert effects.load_effects_table is effect_table.load_effects_table
    assert navigate.build_controller is controllers.build_controller
    assert navigate.CONTROLLERS == ("hybrid", "mppi", "astar-wavefront", "astar-reverse",
                                    "oracle-mppi", "oracle-hybrid")  # fmt: skip


def test_the_mppi_options_validate_alike_in_every_file_that_holds_them(tmp_path: Path):
    from conftest import collection_settings
    from pydantic import ValidationError

    from tensegrity_mpc.experiments.grid import ExperimentConfig
    from tensegrity_mpc.experiments.loop import LoopConfig

    options = MPPIOptions(samples=8, horizon=1.5, clearance_penalty=1.0, stall_recovery=5.0)
    loop = LoopConfig(
        training_config="t.toml",
        heldout="h",
        **{f"mppi_{k}": v for k, v in options.model_dump().items()},
    )
    assert loop.mppi_options() == options
    assert ExperimentConfig(**options.model_dump()).mppi_settings() == options.settings()
    for bad in ({"horizon": 0.7}, {"samples": 0}, {"clearance_penalty": -1.0}):
        with pytest.raises(ValidationError):
            MPPIOptions(**bad)
        with pytest.raises(ValidationError):
            ExperimentConfig(**bad)
        prefixed = {f"mppi_{k}": v for k, v in bad.items()}
        with pytest.raises(ValidationError):
            LoopConfig(training_config="t.toml", heldout="h", **prefixed)
        with pytest.raises(ValidationError):
            collection_settings(**prefixed)


def test_the_footprint_constants_match_the_robot_at_rest():
    """The planners' footprint is the resting size, rounded (measured with MuJoCo)."""
    from tensegrity_mpc.control.astar import FOOTPRINT_DEPTH, FOOTPRINT_WIDTH
    from tensegrity_mpc.control.costmap import FOOTPRINT_RADIUS
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    depth, width, _ = resting_dimensions(RobotParameters())
    assert abs(FOOTPRINT_DEPTH - depth) < 0.005
    assert abs(FOOTPRINT_WIDTH - width) < 0.005
    assert abs(FOOTPRINT_RADIUS - width / 2) < 0.005


def test_progress_goes_to_stderr_as_plain_lines_in_a_log(tmp_path: Path):
    from conftest import run_cli

    result = run_cli(
        "navigate", "--course", "flat", "--controller", "astar-reverse",
        "--primitive-effects", "table", "--time-limit", "0.5", "--out", str(tmp_path / "a"),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "simulated s: t" in result.stderr and "simulated s" not in result.stdout
    assert result.stdout.startswith("failure (time limit) after 0.5 s")


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    import tempfile

    episodes = {}
    with tempfile.TemporaryDirectory() as folder:
        for case in REFERENCE_CASES:
            result = run_reference(case, Path(folder) / case)
            episodes[case] = {key: result[key] for key in SUMMARY_KEYS}
            episodes[case].update(
                final_distance_to_goal=result["final_distance_to_goal"],
                path=stored_path(result["path"]),
                path_points=len(result["path"]),
            )
    stored = json.loads(REFERENCE.read_text())
    stored["recordings"][cpu_key()] = {
        "recorded_with": input("recorded with (commit, machine): "),
        "bundled_model_sha256": bundled_model_sha256(),
        "episodes": episodes,
    }
    REFERENCE.write_text(json.dumps(stored, indent=1) + "\n")


def test_a_registered_controller_is_known_to_navigate(tmp_path: Path):
    """A user's controller, registered by name, runs through ``navigate`` like a bundled one
    (and stall recovery wraps it though it has no warm start to forget)."""
    from conftest import run_cli

    from tensegrity_mpc.control.recovery import StallRecovery
    from tensegrity_mpc.experiments import controllers

    @controllers.register("still")
    def still(context):
        return StallRecovery(Scripted(), context.settings, context.sim.params.control_period)

    try:
        result = run_cli(
            "navigate", "--course", "flat", "--controller", "still", "--stall-recovery", "1",
            "--time-limit", "0.5", "--out", str(tmp_path / "run"),
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        saved = json.loads((tmp_path / "run" / "result.json").read_text())
        assert saved["controller"] == "still" and saved["mode_counts"] == {"scripted": 50}
    finally:
        controllers.CONTROLLERS.pop("still")
    refused = run_cli("navigate", "--course", "flat", "--controller", "still", "--out",
                      str(tmp_path / "gone"))  # fmt: skip
    assert refused.returncode == 2 and "unknown controller 'still'" in refused.stderr
