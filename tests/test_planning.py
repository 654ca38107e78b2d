"""evaluate-planning: a model's ranking of MPPI's candidates against MuJoCo's."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import ClassVar

import pytest
import torch
from conftest import run_cli

from tensegrity_mpc.interfaces import Prediction


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("planning") / "run"
    result = run_cli(
        "evaluate-planning",
        "--model",
        "oracle=oracle",
        "--courses",
        "flat_obstacles",
        "--courses",
        "obstacle_course_3d",  # kept out of training, but these are evaluation states
        "--states",
        "2",
        "--samples",
        "8",
        "--record-seconds",
        "5",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    return out


def test_mujoco_as_the_model_ranks_perfectly(evaluated: Path):
    results = json.loads((evaluated / "planning.json").read_text())
    overall = results["models"]["oracle"]["all"]
    assert overall["states"] == 4
    assert results["models"]["oracle"]["obstacle_course_3d"]["states"] == 2
    assert overall["spearman"] == pytest.approx(1.0)
    assert overall["regret"] == pytest.approx(0.0, abs=1e-9)
    assert overall["top10"] == 1.0
    assert overall["cost_error"] == pytest.approx(0.0, abs=1e-9)
    assert overall["spread"] > 0.0
    assert overall["cost_bias"] == pytest.approx(0.0, abs=1e-9)
    assert "cost error about it (m)" in (evaluated / "planning.md").read_text()
    assert "cost_bias,cost_error,spread" in (evaluated / "planning.csv").read_text().splitlines()[0]
    for name in ("planning.csv", "planning.md", "planning.png"):
        assert (evaluated / name).stat().st_size > 0
    assert (evaluated / "episodes" / "manifest.json").is_file(), "the states are kept"


class StandStill:
    """A "model" that predicts the robot stays where it is, whatever the commands."""

    command_history = 0
    control_period = 0.01

    def __init__(self, course) -> None:
        pass

    def belief(self, history):
        return torch.as_tensor(history.observations[-1].end_caps, dtype=torch.float32)

    def rollout(self, belief, controls):
        samples, steps, _ = controls.shape
        return Prediction(belief.expand(samples, steps, 6, 3), None)


def test_a_model_that_predicts_no_motion_scores_clearly_worse(evaluated: Path):
    from tensegrity_mpc.experiments.planning import evaluate_planning, oracle_factory

    results = evaluate_planning(
        {"oracle": oracle_factory(), "still": StandStill},
        evaluated / "episodes",
        states=2,
        samples=8,
    )
    oracle, still = results["models"]["oracle"]["all"], results["models"]["still"]["all"]
    assert still["spearman"] == 0.0 < oracle["spearman"]
    assert still["regret"] > oracle["regret"] == pytest.approx(0.0, abs=1e-9)
    # Its costs are off by about as much as the candidates' real progress (every state's
    # spread is the same for both models: MuJoCo's).
    assert still["cost_error"] > 0.0
    assert oracle["cost_error"] == pytest.approx(0.0, abs=1e-9)
    assert still["spread"] == oracle["spread"] > 0.0
    # State by state, against the first model named: lower on every one of the 4 states.
    paired = {row["course"]: row for row in results["paired"]}
    assert set(paired) == {"flat_obstacles", "obstacle_course_3d", "all"}
    overall = paired["all"]
    assert (overall["model"], overall["against"], overall["states"]) == ("still", "oracle", 4)
    assert (overall["spearman_higher"], overall["spearman_lower"]) == (0, 4)
    assert overall["spearman_difference"] == pytest.approx(-1.0)
    assert overall["sign_test_p"] == pytest.approx(0.125)  # 2 x 0.5 ** 4
    # Term by term: MuJoCo is right in each; the still "model" is wrong where the CoM goes.
    oracle_terms, still_terms = oracle["terms"], still["terms"]
    assert {"running", "terminal", "goal", "bounds"} <= set(oracle_terms) == set(still_terms)
    for metrics in oracle_terms.values():
        assert metrics["cost_error"] == pytest.approx(0.0, abs=1e-9)
    assert oracle_terms["terminal"]["spearman_alone"] == pytest.approx(1.0)
    assert still_terms["terminal"]["cost_error"] > 0.0
    assert still_terms["terminal"]["spearman_alone"] < 1.0
    assert still["parts"]["com"]["spearman_alone"] < 1.0
    assert oracle["parts"]["com"]["spearman_alone"] == pytest.approx(1.0)


def test_mujoco_with_a_wrong_parameter_is_a_model_of_its_own(evaluated: Path):
    """``oracle_factory(params=...)``: the true parameters rank as MuJoCo itself; doubled
    friction and motor masses reach the simulator and give costs other than MuJoCo's."""
    import dataclasses

    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.experiments.planning import evaluate_planning, oracle_factory
    from tensegrity_mpc.robot import RobotParameters

    true = RobotParameters()
    wrong = dataclasses.replace(true, friction=2 * true.friction, motor_mass=2 * true.motor_mass)
    results = evaluate_planning(
        {"same": oracle_factory(params=true), "wrong": oracle_factory(params=wrong)},
        evaluated / "episodes",
        states=2,
        samples=8,
    )
    same, off = results["models"]["same"]["all"], results["models"]["wrong"]["all"]
    assert same["spearman"] == pytest.approx(1.0)
    assert same["cost_error"] == pytest.approx(0.0, abs=1e-9)
    assert off["cost_error"] > 1e-4, "the wrong parameters reach the simulator"
    model = oracle_factory(params=wrong)(load_course("flat_obstacles"))
    assert model.oracle.params == wrong
    assert model.oracle.model.geom_friction[:, 0].max() == pytest.approx(wrong.friction)


def test_the_paired_table_is_written(evaluated: Path, tmp_path: Path):
    from tensegrity_mpc.experiments.planning import paired_comparison, write_planning

    results = json.loads((evaluated / "planning.json").read_text())
    assert results["paired"] == [], "one model: nothing to pair"
    # A second "model" that is the oracle's copy with a worse Spearman on one state.
    for index, state in enumerate(results["states"]):
        state["copy"] = dict(state["oracle"], spearman=0.5 if index == 0 else 1.0)
    courses = [*sorted({s["course"] for s in results["states"]}), "all"]
    results["models"]["copy"] = results["models"]["oracle"]
    results["paired"] = paired_comparison(results["states"], ["oracle", "copy"], courses)
    overall = results["paired"][-1]
    assert (overall["spearman_higher"], overall["spearman_lower"], overall["spearman_equal"]) == (
        0,
        1,
        3,
    )
    assert overall["sign_test_p"] == pytest.approx(1.0)
    markdown = write_planning(results, tmp_path / "paired")["md"].read_text()
    assert "| copy | oracle | all | 4 | 0 | 1 | 3 | +0.00 | 1 |" in markdown
    assert "| oracle | terminal | 0.000 | 1.00 |" in markdown
    assert "| oracle | all com terms | 0.000 | 1.00 |" in markdown


def test_the_term_breakdown_names_the_term_that_ranks_wrong():
    """A model right but for a shared offset in one term and reversed in the other: only
    the reversed term costs the ranking; the terms add up as the navigation cost adds."""
    import numpy as np

    from tensegrity_mpc.control.cost import total_cost
    from tensegrity_mpc.experiments.planning import term_breakdown

    true_terms = {"terminal": np.array([0.0, 1.0, 2.0, 3.0]), "heading": np.full(4, 0.1)}
    true = total_cost(true_terms)
    assert np.allclose(true, [0.1, 1.1, 2.1, 3.1])
    predicted = {
        "terminal": true_terms["terminal"] + 5.0,
        "heading": np.array([9.0, 6.0, 3.0, 0.0]),
    }
    breakdown = term_breakdown(predicted, true_terms, true)
    assert breakdown["terminal"]["cost_error"] == pytest.approx(0.0)
    assert breakdown["terminal"]["spearman_alone"] == pytest.approx(1.0)
    # heading errors 8.9, 5.9, 2.9, -0.1 about their median 4.4: 4.5, 1.5, 1.5, 4.5.
    assert breakdown["heading"]["cost_error"] == pytest.approx(3.0)
    assert breakdown["heading"]["spearman_alone"] == pytest.approx(-1.0)
    # Groups of terms: errors added before they are judged; absent terms left out.
    parts = term_breakdown(
        predicted, true_terms, true, {"both": ("terminal", "heading"), "body": ("body",)}
    )
    assert set(parts) == {"both"}
    assert parts["both"]["cost_error"] == pytest.approx(3.0)  # the shared 5 is bias
    assert parts["both"]["spearman_alone"] == pytest.approx(-1.0)


def test_the_sign_test():
    from tensegrity_mpc.experiments.planning import sign_test

    assert sign_test(9, 1) == pytest.approx(22 / 1024)  # 2 x (1 + 10) / 2 ** 10
    assert sign_test(0, 0) == 1.0
    assert sign_test(3, 3) == pytest.approx(1.0)


def test_states_recorded_from_the_course_start(tmp_path: Path):
    out = tmp_path / "run"
    arguments = ["evaluate-planning", "--model", "oracle=oracle", "--courses", "flat"]
    options = ["--states", "1", "--samples", "4", "--record-seconds", "5"]
    result = run_cli(*arguments, *options, "--record-starts", "course", "--out", str(out))
    assert result.returncode == 0, result.stderr
    manifest = json.loads((out / "episodes" / "manifest.json").read_text())
    assert manifest["settings"]["starts"] == "course"
    refused = run_cli(*arguments, "--record-starts", "here", "--out", str(tmp_path / "bad"))
    assert refused.returncode == 2 and "starts" in refused.stderr
    assert "Traceback" not in refused.stderr and not (tmp_path / "bad").exists()


class Recorder(StandStill):
    """StandStill that keeps the candidates it was given."""

    seen: ClassVar[list[torch.Tensor]] = []

    def rollout(self, belief, controls):
        Recorder.seen.append(controls.clone())
        return super().rollout(belief, controls)


def test_mppi_alone_s_candidates_with_its_preset(evaluated: Path):
    """``--preset gentle``: MPPI alone's 4 s horizon and cost, and the primitives' patterns
    from the robot's present face among the candidates (the last ones), as navigate's
    MPPI has them; MuJoCo still ranks them perfectly."""
    from tensegrity_mpc.control.proposals import PrimitiveProposals
    from tensegrity_mpc.data.episode import load_episode
    from tensegrity_mpc.experiments.planning import evaluate_planning, history_at, oracle_factory

    Recorder.seen = []
    results = evaluate_planning(
        {"oracle": oracle_factory(), "recorder": Recorder},
        evaluated / "episodes",
        states=1,
        samples=12,
        preset="gentle",
    )
    assert results["preset"] == "gentle" and results["horizon_s"] == 4.0
    assert results["models"]["oracle"]["all"]["spearman"] == pytest.approx(1.0)
    first = results["states"][0]
    episode = load_episode(evaluated / "episodes" / first["episode"])
    observation = history_at(episode, first["index"], 1).observations[-1]
    proposals = PrimitiveProposals(8, 50, 0.5)(observation)
    controls = Recorder.seen[0]
    assert controls.shape == (12, 400, 6)
    torch.testing.assert_close(controls[-len(proposals) :], proposals.clamp(-1.0, 1.0))
    # The tuned preset (the default) has none: 2 s and Gaussian samples only.
    Recorder.seen = []
    tuned = evaluate_planning({"recorder": Recorder}, evaluated / "episodes", states=1, samples=12)
    assert tuned["preset"] == "tuned" and Recorder.seen[0].shape == (12, 200, 6)


def test_the_preset_on_the_command_line(evaluated: Path, tmp_path: Path):
    out = tmp_path / "run"
    arguments = ["--model", "oracle=oracle", "--episodes", str(evaluated / "episodes")]
    options = ["--states", "1", "--samples", "12", "--preset", "gentle", "--out", str(out)]
    result = run_cli("evaluate-planning", *arguments, *options)
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "planning.json").read_text())
    assert results["preset"] == "gentle" and results["horizon_s"] == 4.0
    assert "gentle preset" in (out / "planning.md").read_text()


def test_a_course_file_is_labelled_with_its_name(tmp_path: Path):
    """States recorded on a course given as a TOML file: the tables name the course, not
    the file's path (which the dataset's manifest keeps)."""
    course_file = tmp_path / "courses" / "entry.toml"
    course_file.parent.mkdir()
    course_file.write_text(
        (Path(__file__).resolve().parents[1] / "configs/courses/low_clearance_entry.toml")
        .read_text(encoding="utf-8")
        .replace('name = "low_clearance_entry"', 'name = "my_entry"'),
        encoding="utf-8",
    )
    out = tmp_path / "run"
    arguments = ["evaluate-planning", "--model", "oracle=oracle", "--courses", str(course_file)]
    options = ["--states", "1", "--samples", "4", "--record-seconds", "5", "--out", str(out)]
    result = run_cli(*arguments, *options)
    assert result.returncode == 0, result.stderr
    results = json.loads((out / "planning.json").read_text())
    assert set(results["models"]["oracle"]) == {"my_entry", "all"}
    assert [state["course"] for state in results["states"]] == ["my_entry"]
    table = (out / "planning.md").read_text()
    assert "| oracle | my_entry | 1 |" in table and str(course_file) not in table
    assert "oracle,my_entry,1," in (out / "planning.csv").read_text()


def test_courses_that_share_a_name_keep_their_paths():
    from tensegrity_mpc.experiments.planning import course_labels

    names = {"flat": "flat", "a/entry.toml": "entry", "b/entry.toml": "entry", "c.toml": "x"}
    assert course_labels(names) == {
        "flat": "flat",
        "a/entry.toml": "a/entry.toml",
        "b/entry.toml": "b/entry.toml",
        "c.toml": "x",
    }


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (("--model", "a=oracle", "--courses", "flat", "--preset", "fast"), "--preset"),
        (("--model", "bundled", "--courses", "flat"), "give NAME=CHECKPOINT or NAME=oracle"),
        (("--model", "a=oracle", "--model", "a=oracle", "--courses", "flat"), "given twice"),
        (("--model", "a=oracle"), "give --courses"),
        (("--model", "a=missing.pt", "--courses", "flat"), "missing.pt"),
        (("--model", "a=oracle", "--courses", "atlantis"), "unknown course 'atlantis'"),
        # --courses a b as collect takes them: the second is a course too
        (("--model", "a=oracle", "--courses", "flat", "atlantis"), "unknown course 'atlantis'"),
    ],
)
def test_bad_arguments_are_refused_in_one_line(arguments, message, tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli("evaluate-planning", *arguments, "--out", str(out))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert not out.exists()


@pytest.mark.parametrize("preset", ["turning", "tuned"])
def test_the_agreement_benchmark_finds_the_observation_history(preset: str):
    """``benchmarks/planning_agreement.py`` rolls its plans out from the GNN controller's
    observation history. With stall recovery on (``tuned``) the controller is wrapped in
    ``StallRecovery``, whose own ``history`` is a list of positions: the benchmark once
    took that list and failed after driving the whole episode."""
    import importlib.util

    from tensegrity_mpc.control.settings import MPPIOptions
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.experiments.controllers import build_controller
    from tensegrity_mpc.interfaces import ObservationHistory
    from tensegrity_mpc.model.bundled import bundled_model_path
    from tensegrity_mpc.sim import TensegritySim

    path = Path(__file__).parents[1] / "benchmarks" / "planning_agreement.py"
    spec = importlib.util.spec_from_file_location("planning_agreement", path)
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    course = load_course("flat")
    sim = TensegritySim(course, seed=0)
    settings = MPPIOptions(preset=preset, samples=12, horizon=1.0).settings()
    controller = build_controller("hybrid", course, sim, bundled_model_path(), 0, settings)
    controller.reset(sim.reset())
    assert (settings.stall_time > 0) == (preset == "tuned")
    assert isinstance(benchmark.mppi_history(controller), ObservationHistory)


def test_the_agreement_benchmark_prints_each_primitive_s_turn_and_cost():
    """The whole benchmark on a tiny case: every primitive's progress, turn (degrees) and
    whole cost by the GNN and by MuJoCo, and the random plans' least cost."""
    import subprocess
    import sys

    path = Path(__file__).parents[1] / "benchmarks" / "planning_agreement.py"
    arguments = ["--course", "flat", "--until", "0.5", "--samples", "4", "--horizon", "1"]
    # The heading options replay a trial run with them on top of its preset.
    terms = ["--heading-measure", "angle", "--heading-terminal-weight", "0.5"]
    result = subprocess.run(
        [sys.executable, str(path), *arguments, "--controller", "mppi", "--proposals", *terms],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert any(line.startswith("plans turning > 20 degrees") for line in lines)
    rows = [line for line in lines if " from phase " in line]
    assert len(rows) == 8, result.stdout  # four primitives from each of two phases
    # Per model (bundled, MuJoCo): progress (m), turn (degrees), cost (m).
    assert all(len(row.split("phase")[1].split()) == 1 + 2 * 3 for row in rows), rows
    assert any(line.startswith("MuJoCo: the random plans' least cost") for line in lines)


def test_the_ensemble_benchmark_averages_its_members_predictions():
    """``benchmarks/ensemble_planning.py``'s ensemble: the mean of its members' end caps and
    rest lengths, the longest command history among them."""
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "ensemble_planning.py"
    spec = importlib.util.spec_from_file_location("ensemble_planning", path)
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)

    class Constant:
        control_period = 0.01

        def __init__(self, value: float, command_history: int) -> None:
            self.value, self.command_history = value, command_history

        def belief(self, history):
            return self.value

        def rollout(self, belief, controls):
            samples, steps, _ = controls.shape
            return Prediction(
                torch.full((samples, steps, 6, 3), belief), torch.full((samples, steps, 6), belief)
            )

    ensemble = benchmark.Ensemble([Constant(1.0, 3), Constant(2.0, 10)])
    assert ensemble.command_history == 10 and ensemble.control_period == 0.01
    prediction = ensemble.rollout(ensemble.belief(None), torch.zeros(4, 5, 6))
    assert prediction.end_caps.shape == (4, 5, 6, 3)
    assert torch.all(prediction.end_caps == 1.5) and torch.all(prediction.rest_lengths == 1.5)


def test_the_state_two_observations_imply():
    """``physics_state_from_observations``: at rest the pose, the motors and zero velocity;
    in motion the end caps exactly, the rods' centre velocities to finite-difference
    accuracy, and no spin about an axis (which no end cap shows)."""
    import numpy as np

    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.sim.oracle import physics_state_from_observations
    from tensegrity_mpc.sim.simulator import TensegritySim, end_caps_from_qpos

    sim = TensegritySim(load_course("flat"))
    first = sim.reset(seed=0)
    model, nq, nv = sim.model, sim.model.nq, sim.model.nv
    at_rest = physics_state_from_observations(model, first, first)
    assert at_rest.shape == sim.physics_state().shape
    qpos = at_rest[1 : 1 + nq].reshape(3, 7)
    np.testing.assert_allclose(
        end_caps_from_qpos(qpos, sim.params.rod_length), first.end_caps, atol=1e-12
    )
    assert not at_rest[1 + nq : 1 + nq + nv].any()
    np.testing.assert_array_equal(at_rest[1 + nq + nv : 1 + nq + nv + 6], first.rest_lengths)
    previous = first
    for step in range(120):  # a cable pattern that sets the robot rolling
        previous, latest = sim.observation(), sim.step(np.sign(np.sin(step / 20 + np.arange(6))))
    true = sim.physics_state()
    implied = physics_state_from_observations(model, previous, latest)
    qpos = implied[1 : 1 + nq].reshape(3, 7)
    np.testing.assert_allclose(
        end_caps_from_qpos(qpos, sim.params.rod_length), latest.end_caps, atol=1e-9
    )
    true_velocity = true[1 + nq : 1 + nq + nv].reshape(3, 6)
    velocity = implied[1 + nq : 1 + nq + nv].reshape(3, 6)
    assert np.abs(true_velocity[:, :3]).max() > 0.01, "the robot moves"
    # A difference over one 10 ms control period: the mean velocity over it, not the last.
    np.testing.assert_allclose(velocity[:, :3], true_velocity[:, :3], atol=0.03)
    np.testing.assert_allclose(velocity[:, 5], 0.0, atol=1e-12)  # no spin about its axis


def test_mujoco_from_the_observations_alone_ranks_nearly_as_well(evaluated: Path):
    """``oracle-observed`` on the CLI: MuJoCo from the implied state, its rank correlation
    high but not the true state's 1 (a ceiling, not a check)."""
    out = evaluated.parent / "observed"
    result = run_cli(
        "evaluate-planning", "--model", "oracle=oracle", "--model", "observed=oracle-observed",
        "--episodes", str(evaluated / "episodes"), "--states", "2", "--samples", "8",
        "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    models = json.loads((out / "planning.json").read_text())["models"]
    assert models["oracle"]["all"]["spearman"] == pytest.approx(1.0)
    assert 0.5 < models["observed"]["all"]["spearman"] <= 1.0


def test_an_earlier_run_joins_the_tables_without_being_scored_again(evaluated: Path, tmp_path):
    out = tmp_path / "merged"
    earlier = json.loads((evaluated / "planning.json").read_text())
    episodes, reuse = str(evaluated / "episodes"), str(evaluated / "planning.json")
    result = run_cli(
        "evaluate-planning", "--model", "again=oracle", "--episodes", episodes,
        "--reuse", reuse, "--states", "2", "--samples", "8", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    merged = json.loads((out / "planning.json").read_text())
    assert merged["model_names"] == ["oracle", "again"], "the earlier run's models first"
    assert merged["models"]["oracle"] == earlier["models"]["oracle"]
    assert [s["oracle"] for s in merged["states"]] == [s["oracle"] for s in earlier["states"]]
    assert merged["models"]["again"]["all"]["spearman"] == pytest.approx(1.0)
    overall = merged["paired"][-1]
    assert (overall["model"], overall["against"], overall["course"]) == ("again", "oracle", "all")
    assert overall["spearman_equal"] == 4, "MuJoCo against itself: equal at every state"
    markdown = (out / "planning.md").read_text()
    assert "| oracle | all |" in markdown and "| again | all |" in markdown


def test_states_that_differ_are_not_merged(evaluated: Path):
    from tensegrity_mpc.errors import UserError
    from tensegrity_mpc.experiments.planning import merge_planning

    results = json.loads((evaluated / "planning.json").read_text())
    earlier = json.loads((evaluated / "planning.json").read_text())
    earlier["models"] = {"before": earlier["models"]["oracle"]}
    for state in earlier["states"]:
        state["before"] = state.pop("oracle")
    earlier["model_names"] = ["before"]
    merged = merge_planning([(Path("before.json"), earlier)], results)
    assert merged["model_names"] == ["before", "oracle"] == list(merged["models"])
    earlier["states"] = earlier["states"][1:]
    with pytest.raises(UserError, match="its states are not this run's"):
        merge_planning([(Path("before.json"), earlier)], results)
    earlier["samples"] = 16
    with pytest.raises(UserError, match="it has samples 16, this run 8"):
        merge_planning([(Path("before.json"), earlier)], results)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (("--model", "oracle=oracle", "--samples", "8"), "model name 'oracle' given twice"),
        (("--model", "a=oracle", "--samples", "16"), "it has samples 8, this run 16"),
        (("--model", "a=oracle", "--samples", "8", "--seed", "3"), "it has seed 0, this run 3"),
        (
            ("--model", "a=oracle", "--samples", "8", "--preset", "gentle"),
            "it has preset tuned, this run gentle",
        ),
    ],
)
def test_a_run_that_cannot_be_reused_is_refused_in_one_line(
    arguments, message, evaluated: Path, tmp_path: Path
):
    out = tmp_path / "run"
    episodes = str(evaluated / "episodes")
    reuse = str(evaluated / "planning.json")
    result = run_cli(
        "evaluate-planning", *arguments, "--episodes", episodes, "--reuse", reuse,
        "--states", "2", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert not out.exists()


def test_reuse_needs_the_episodes_and_a_planning_json(evaluated: Path, tmp_path: Path):
    out = tmp_path / "run"
    # a planning.json whose states lack a model's records
    truncated = tmp_path / "truncated.json"
    results = json.loads((evaluated / "planning.json").read_text())
    for state in results["states"]:
        del state["oracle"]
    truncated.write_text(json.dumps(results))
    for arguments, message in [
        (("--courses", "flat", "--reuse", str(evaluated / "planning.json")), "needs --episodes"),
        (
            ("--episodes", str(evaluated / "episodes"), "--reuse", str(evaluated / "planning.md")),
            "not a readable planning.json",
        ),
        (
            ("--episodes", str(tmp_path), "--reuse", str(evaluated / "planning.json")),
            "its states come from",
        ),
        (("--episodes", str(tmp_path), "--reuse", str(truncated)), "not an evaluate-planning"),
    ]:
        result = run_cli("evaluate-planning", "--model", "a=oracle", *arguments, "--out", str(out))
        assert result.returncode == 2, result.stderr
        assert "Traceback" not in result.stderr
        assert message in result.stderr, result.stderr
        assert not out.exists()


def test_a_course_whose_episodes_end_too_early_is_named_not_dropped(tmp_path_factory):
    """A course whose every episode is shorter than a horizon used to drop out of the
    figures silently (the loop's low_clearance episode that reached its goal in 1.6 s)."""
    from conftest import noiseless_dataset

    from tensegrity_mpc.errors import UserError
    from tensegrity_mpc.experiments.planning import prepare_states

    dataset = noiseless_dataset(
        tmp_path_factory, "short", courses=["flat"], episodes=1, seed=2, episode_duration=1.5
    )
    with pytest.raises(UserError, match=r"no episode of flat is long enough for a 2 s horizon"):
        prepare_states(dataset, states=1, samples=4, preset="tuned")


def _perturbed_physics_benchmark():
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "perturbed_physics_planning.py"
    spec = importlib.util.spec_from_file_location("perturbed_physics_planning", path)
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    return path, benchmark


def test_the_perturbed_physics_benchmark_scales_one_parameter():
    from tensegrity_mpc.errors import UserError
    from tensegrity_mpc.robot import RobotParameters

    _, benchmark = _perturbed_physics_benchmark()
    true, heavy = RobotParameters(), benchmark.scaled_parameters("mass", 2.0)
    assert heavy.rod_mass == pytest.approx(2 * true.rod_mass)
    assert heavy.friction == true.friction
    slippery = benchmark.scaled_parameters("friction", 0.5)
    assert slippery.friction == pytest.approx(0.4)
    assert slippery.rod_mass == true.rod_mass
    with pytest.raises(UserError, match="not a robot parameter"):
        benchmark.scaled_parameters("stiffness", 2.0)


def test_the_perturbed_physics_benchmark_runs_and_refuses_bad_scales(
    evaluated: Path, tmp_path: Path
):
    """On a tiny case the true parameters (scale 1) score as MuJoCo itself: Spearman 1 and no
    end-cap error; the doubled friction does not; a scale of 0 and an --out that is a file
    are refused in one line, before any work."""
    import subprocess
    import sys

    path, _ = _perturbed_physics_benchmark()
    common = [sys.executable, str(path), "--episodes", str(evaluated / "episodes")]
    common += ["--states", "1", "--samples", "6", "--parameters", "friction"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = tmp_path / "perturbed"
    result = subprocess.run(
        [*common, "--scales", "1", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    rows = {line.split(" | ")[0].strip("| "): line for line in result.stdout.splitlines()}
    assert rows["friction-x1"].startswith("| friction-x1 | 1.00 | 0.000 | 0.000 |")
    assert rows["friction-x1"].endswith("| 0.0 |")
    errors = json.loads((out / "trajectory_error.json").read_text())
    assert max(errors["friction-x1"]) == pytest.approx(0.0, abs=1e-12)
    assert min(errors["friction-x2"]) > 1e-4
    assert (out / "planning.json").is_file() and (out / "planning.md").is_file()
    refused = subprocess.run(
        [*common, "--scales", "0", "--out", str(tmp_path / "refused")],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1].endswith("every scale must be positive")
    assert not (tmp_path / "refused").exists()
    a_file = tmp_path / "a_file"
    a_file.write_text("kept\n")
    refused = subprocess.run(
        [*common, "--out", str(a_file)], capture_output=True, text=True, timeout=600, env=env
    )
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1].endswith("not an empty folder")
    assert a_file.read_text() == "kept\n"
