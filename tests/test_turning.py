"""MPPI that turns by itself: proposals in the generic MPPI, the primitives as open-loop
plans, and the navigation MPPI that puts them among its candidates."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_cli

from tensegrity_mpc import geometry
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.control.proposals import PrimitiveProposals
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.data.windows import LoadedEpisode, TrajectoryDataset
from tensegrity_mpc.primitives import load_gait_library
from tensegrity_mpc.primitives.plans import open_loop_plan
from tensegrity_mpc.primitives.runner import gait_phases
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim import TensegritySim

# A toy vehicle that rolls along its heading by ``ROLL`` x u_0 per step and turns by
# ``TURN`` only on a coordinated pattern: every control <= -0.9 at one step, every one
# >= 0.9 at the next (a Gaussian sample makes it with probability ~1e-6 per step pair).
ROLL, TURN, CHANNELS, HORIZON = 0.1, math.pi / 6, 4, 6
GOAL = torch.tensor([0.0, 1.0])


def load_benchmark(name: str):
    """The module of ``benchmarks/NAME.py`` (the benchmarks are scripts, not a package)."""
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def dataset_of(end_caps: np.ndarray, course_name: str = "flat") -> TrajectoryDataset:
    """A one-episode dataset in memory with these end caps ``[T + 1, 6, 3]`` (m), zero
    commands and rest lengths: for the benchmarks that read episodes."""
    steps = end_caps.shape[0] - 1
    episode = LoadedEpisode(
        name="a/episode-000000.npz",
        course={},
        course_name=course_name,
        end_caps=end_caps,
        rest_lengths=np.zeros((steps + 1, 6)),
        commands=np.zeros((steps, 6)),
    )
    dataset = TrajectoryDataset.__new__(TrajectoryDataset)
    dataset.episodes = [episode]
    return dataset


def ratchet_dynamics(state: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """``state`` ``[7]`` (x, y, heading, the last command ``[4]``), ``controls``
    ``[M, T, 4]`` -> states ``[M, T, 7]``."""
    samples, steps, _ = controls.shape
    x = state[0].expand(samples).clone()
    y = state[1].expand(samples).clone()
    heading = state[2].expand(samples).clone()
    previous = state[3:].expand(samples, CHANNELS)
    path = []
    for step in range(steps):  # a test's toy: a loop over 6 steps is fine here
        command = controls[:, step]
        pattern = (previous <= -0.9).all(dim=1) & (command >= 0.9).all(dim=1)
        heading = heading + TURN * pattern.to(heading.dtype)
        x = x + ROLL * command[:, 0] * torch.cos(heading)
        y = y + ROLL * command[:, 0] * torch.sin(heading)
        previous = command
        path.append(torch.cat([torch.stack([x, y, heading], dim=1), command], dim=1))
    return torch.stack(path, dim=1)


def distance_cost(states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    return (states[:, -1, :2] - GOAL).norm(dim=1) + (states[:, :, :2] - GOAL).norm(dim=2).mean(1)


def turn_then_roll() -> torch.Tensor:
    """The one proposal ``[1, T, 4]``: the turning pattern, then rolling forward."""
    plan = torch.zeros(1, HORIZON, CHANNELS)
    plan[0, 0] = -1.0
    plan[0, 1] = 1.0
    plan[0, 2:, 0] = 1.0
    return plan


def toy_mppi(samples: int = 8, noise_sigma: float = 1.0, seed: int = 0, proposals=None) -> MPPI:
    """The generic MPPI on the toy vehicle (``HORIZON`` steps, controls in [-1, 1])."""
    return MPPI(
        dynamics=ratchet_dynamics,
        cost=distance_cost,
        nu=CHANNELS,
        horizon=HORIZON,
        num_samples=samples,
        temperature=0.01,
        noise_sigma=noise_sigma,
        u_min=-1.0,
        u_max=1.0,
        seed=seed,
        proposals=proposals,
    )


def drive(proposals, solves: int = 40, seed: int = 0) -> torch.Tensor:
    """Run the MPPI closed loop on the toy vehicle; its final state ``[7]``."""
    mppi = toy_mppi(128, seed=seed, proposals=proposals)
    state = torch.zeros(3 + CHANNELS)
    for _ in range(solves):
        plan = mppi.command(state)
        state = ratchet_dynamics(state, plan[None, :1])[0, -1]
    return state


def test_proposals_let_the_generic_mppi_make_a_turn_gaussian_sampling_never_finds():
    plain = drive(None)
    with_proposal = drive(lambda state: turn_then_roll())
    assert float((plain[:2] - GOAL).norm()) > 0.9, "Gaussian samples found the pattern"
    assert abs(float(plain[2])) < 1e-6
    assert float((with_proposal[:2] - GOAL).norm()) < 0.15
    assert float(with_proposal[2]) == pytest.approx(3 * TURN)


def test_proposals_take_the_last_samples_and_keep_the_random_stream():
    proposal = turn_then_roll()
    plain = toy_mppi(noise_sigma=0.5, seed=3).candidates()
    proposed = toy_mppi(noise_sigma=0.5, seed=3).candidates(proposal)
    assert torch.equal(proposed[-1], proposal[0])
    assert torch.equal(plain[:-1], proposed[:-1]), "the other samples are the same draws"
    assert torch.equal(proposed[0], torch.zeros(HORIZON, CHANNELS)), "sample 0 is the nominal"


@pytest.mark.parametrize(
    ("proposals", "message"),
    [
        (torch.zeros(2, HORIZON + 1, CHANNELS), r"proposals are \[P, 6, 4\]"),
        (torch.zeros(HORIZON, CHANNELS), r"proposals are \[P, 6, 4\]"),
        (torch.zeros(8, HORIZON, CHANNELS), "leave no room for the nominal"),
        (torch.full((1, HORIZON, CHANNELS), math.nan), "finite"),
    ],
)
def test_bad_proposals_are_refused(proposals, message):
    mppi = toy_mppi()
    with pytest.raises(ValueError, match=message):
        mppi.command(torch.zeros(3 + CHANNELS), proposals)


@pytest.fixture(scope="module")
def resting() -> tuple[TensegritySim, object]:
    sim = TensegritySim(load_course("flat"), seed=0)
    return sim, sim.reset()


@pytest.mark.parametrize(("name", "sign"), [("cw", -1.0), ("ccw", 1.0)])
def test_a_turn_played_open_loop_on_half_second_knots_turns_in_mujoco(name, sign):
    sim = TensegritySim(load_course("flat"), seed=0)
    observation = sim.reset()
    library, params = load_gait_library(), sim.params
    _, _, phases = gait_phases(name, observation.end_caps, library, params)
    plan = open_loop_plan(phases, observation.rest_lengths, 16, 0.5, library.tracking, params)
    assert np.abs(plan).max() <= 1.0 and not plan[-1].any(), "ends at rest, holding still"
    start = geometry.heading_angle(observation.end_caps)
    for knot in plan:
        for _ in range(50):
            observation = sim.step(knot)
    turned = float(geometry.wrap_angle(geometry.heading_angle(observation.end_caps) - start))
    assert sign * turned > math.radians(20.0), math.degrees(turned)
    moved = geometry.robot_center_of_mass(observation.end_caps)[:2]
    assert np.linalg.norm(moved - sim.reset().end_caps.mean(0)[:2]) < 0.08, "turns in place"


def test_later_phases_continue_a_pattern_under_way(resting):
    sim, observation = resting
    library, params = load_gait_library(), sim.params
    _, _, phases = gait_phases("cw", observation.end_caps, library, params)
    at_first_targets = phases[0][0]
    rest = open_loop_plan(phases, at_first_targets, 8, 0.5, library.tracking, params, start_phase=1)
    whole = open_loop_plan(phases, observation.rest_lengths, 16, 0.5, library.tracking, params)
    first_phase_knots = int(np.argmax(np.abs(whole - rest[0]).max(axis=1) < 1e-9))
    assert first_phase_knots > 0, "the second phase's first knot appears in the whole plan"
    np.testing.assert_allclose(whole[first_phase_knots : first_phase_knots + 4], rest[:4])
    with pytest.raises(ValueError, match="start_phase"):
        open_loop_plan(phases, at_first_targets, 8, 0.5, library.tracking, params, start_phase=3)


def test_primitive_proposals_follow_the_face_and_the_cable_lengths(resting):
    _, observation = resting
    proposals = PrimitiveProposals(knots=4, knot_steps=50, knot_duration=0.5)
    plans = proposals(observation)
    assert plans.shape == (8, 200, 6) and plans.dtype == torch.float32
    assert float(plans.abs().max()) <= 1.0
    assert torch.equal(plans, proposals(observation)), "deterministic"
    # Each knot is constant over its 50 steps.
    assert torch.equal(plans[:, ::50].repeat_interleave(50, dim=1), plans)
    # On another face the same primitives drive other cables.
    other = TensegritySim(load_course("flat"), seed=0, face=3).reset()
    params = RobotParameters()
    assert (
        gait_phases("cw", other.end_caps, load_gait_library(), params)[0]
        != gait_phases("cw", observation.end_caps, load_gait_library(), params)[0]
    )
    assert not torch.equal(proposals(other), plans)


def navigate(tmp_path: Path, course: str, controller: str, *options: str):
    """``tensegrity-mpc navigate`` into ``tmp_path/run``: the CLI result."""
    return run_cli(
        "navigate",
        "--course",
        course,
        "--controller",
        controller,
        "--out",
        str(tmp_path / "run"),
        *options,
    )


def test_mppi_with_primitive_proposals_is_mppi_only(tmp_path: Path):
    result = navigate(
        tmp_path,
        "flat_obstacles",
        "mppi",
        *("--time-limit", "1.5", "--samples", "16", "--primitive-proposals"),
    )
    assert result.returncode == 0, result.stderr
    record = json.loads((tmp_path / "run" / "result.json").read_text())
    assert record["mppi_settings"]["primitive_proposals"] is True
    assert set(record["mode_counts"]) == {"mppi"}
    shares = [decision["proposal_weight"] for decision in record["decisions"]]
    assert shares and all(0.0 <= share <= 1.0 for share in shares)


def test_the_turning_preset_is_tuned_with_proposals_heading_and_a_longer_horizon():
    from tensegrity_mpc.control.settings import PRESETS, MPPIOptions

    turning = MPPIOptions(preset="turning").settings()
    tuned = MPPIOptions(preset="tuned").settings()
    assert (turning.primitive_proposals, turning.heading_weight, turning.horizon) == (
        True,
        1.0,
        4.0,
    )
    assert turning.clearance_penalty == tuned.clearance_penalty
    assert turning.stall_time == 0.0, "no cable release MPPI did not choose"
    assert not PRESETS["paper"]["primitive_proposals"]
    assert not PRESETS["tuned"]["primitive_proposals"]
    # An option given explicitly wins over the preset.
    assert not MPPIOptions(preset="turning", primitive_proposals=False).primitive_proposals


def test_an_unknown_preset_is_refused_in_one_line(tmp_path: Path):
    result = navigate(tmp_path, "flat", "mppi", "--preset", "turns")
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    assert "--preset" in result.stderr and "turning" in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_too_few_samples_for_the_proposals_is_refused_in_one_line(tmp_path: Path):
    result = navigate(
        tmp_path, "flat", "mppi", *("--preset", "turning", "--samples", "8", "--time-limit", "0.5")
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "--samples: primitive proposals take 8 of the samples" in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_the_oracle_runs_the_same_controller_with_proposals(tmp_path: Path):
    result = navigate(
        tmp_path,
        "flat",
        "oracle-mppi",
        *("--preset", "turning", "--samples", "12", "--time-limit", "0.5"),
    )
    assert result.returncode == 0, result.stderr
    record = json.loads((tmp_path / "run" / "result.json").read_text())
    assert set(record["mode_counts"]) == {"oracle-mppi"}, "MPPI's commands only"
    assert record["decisions"][0]["proposal_weight"] is not None


def test_the_proposal_count_the_options_check_is_the_bundled_gaits_count():
    from tensegrity_mpc.control.settings import PRIMITIVE_PROPOSAL_COUNT

    proposals = PrimitiveProposals(knots=4, knot_steps=50, knot_duration=0.5)
    assert proposals.count == PRIMITIVE_PROPOSAL_COUNT


def test_the_gentle_preset_is_turning_with_the_gentle_cost_to_go():
    """``gentle``: turning, plus the angle measure, a terminal heading weight of 0.5 and
    the cosine up slopes, 0.3 m past their tops and under ceilings; nothing else differs;
    MPPI alone's default (and the oracle's, the same controller)."""
    from tensegrity_mpc.control.settings import PRESETS, MPPIOptions, default_preset

    gentle, turning = PRESETS["gentle"], PRESETS["turning"]
    differ = {name for name in turning if gentle[name] != turning[name]}
    assert differ == {
        "heading_measure",
        "heading_terminal_weight",
        "heading_on_slopes",
        "heading_cosine_under_ceilings",
        "heading_cosine_past_climbs",
    }
    settings = MPPIOptions(preset="gentle").settings()
    assert (settings.heading_measure, settings.heading_terminal_weight) == ("angle", 0.5)
    assert settings.heading_on_slopes == "cosine-uphill"
    assert settings.heading_cosine_under_ceilings and settings.preset == "gentle"
    assert settings.heading_cosine_past_climbs == 0.3
    assert default_preset("mppi") == default_preset("oracle-mppi") == "gentle"
    assert default_preset("hybrid") == "tuned"


def test_each_controller_takes_its_own_default_preset_in_an_experiment(tmp_path: Path):
    from tensegrity_mpc.experiments.grid import ExperimentConfig

    config = ExperimentConfig(courses=["flat"], controllers=["hybrid", "mppi", "oracle-mppi"])
    assert config.mppi_settings("hybrid").preset == "tuned"
    assert config.mppi_settings("mppi").preset == "gentle"
    assert config.mppi_settings("oracle-mppi").preset == "gentle"
    named = ExperimentConfig(courses=["flat"], controllers=["mppi"], preset="tuned", samples=8)
    assert (named.mppi_settings("mppi").preset, named.mppi_settings("mppi").samples) == (
        "tuned",
        8,
    )
    config_file = tmp_path / "experiment.toml"
    config_file.write_text('courses = ["flat"]\ncontrollers = ["hybrid", "mppi"]\nsamples = 8\n')
    result = run_cli("experiment", "--config", str(config_file), "--out", str(tmp_path / "run"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "mppi: samples: primitive proposals take 8 of the samples" in result.stderr
    assert not (tmp_path / "run").exists()


def test_the_help_names_every_presets_value():
    import re

    def help_text(command: str) -> str:
        """The command's ``--help`` as one line of words, the box drawing removed."""
        result = run_cli(command, "--help")
        return " ".join(re.sub(r"[│╭╮╰╯─]", " ", result.stdout).split())

    text = help_text("navigate")
    swallowed = "brackets were swallowed as markup"
    assert "(paper off; tuned off; turning on; gentle on; hill off)" in text, swallowed
    assert "(paper 2 s; tuned 2 s; turning 4 s; gentle 4 s; hill 2 s)" in text
    assert "come from (default: gentle for mppi and oracle-mppi; for hybrid" in text, swallowed
    assert 'pip install -e ".[rerun]"' in text, swallowed
    text = help_text("collect")
    assert "(default: gentle for mppi and oracle-mppi, tuned for the others)" in text, swallowed


def test_the_course_sections_benchmark_times_each_section_by_the_com_s_x():
    """``benchmarks/course_sections.py``: the time from entering each section to entering
    the next; blank from the first section a trial never left."""
    benchmark = load_benchmark("course_sections")
    xs = [0.0, 0.5, 1.4, 2.0, 3.2, 4.5]
    decisions = [{"time": 10.0 * k, "com": [x, 0.0, 0.09]} for k, x in enumerate(xs)]
    result = {"decisions": decisions, "time": 55.0}
    assert benchmark.section_times(result, (1.3, 3.1, 4.1, 5.6)) == [20.0, 20.0, 10.0, None, None]
    assert benchmark.section_times(result, (1.3, 3.1)) == [20.0, 20.0, 15.0]


def test_the_passage_progress_benchmark_keeps_each_run_s_trials_apart(tmp_path: Path):
    """``benchmarks/passage_progress.py`` given two run folders prints each folder's trials
    under its own name (pooled, two runs' trials of one seed read as one run's)."""
    import subprocess
    import sys

    def write_trial(run: Path, success: bool, time: float) -> None:
        # 2 decisions a second, straight up the passage's axis (x = 2 m) from y = 0.6 m.
        times, heading = np.arange(0.0, time, 0.5), math.pi / 2
        decisions = [
            {
                "mode": "mppi",
                "time": float(t),
                "com": [2.0, 0.6 + 0.01 * t, 0.08],
                "heading": heading,
            }
            for t in times
        ]
        result = {
            "course": "narrow_passage",
            "controller": "mppi",
            "seed": 0,
            "success": success,
            "time": time,
            "modes": ["mppi"] * 10,
            "path": [[2.0, 0.6 + 0.01 * t] for t in times],
            "decisions": decisions,
        }
        folder = run / "trials/narrow_passage/mppi/bundled/trial-000"
        folder.mkdir(parents=True)
        (folder / "result.json").write_text(json.dumps(result))

    write_trial(tmp_path / "run_a", True, 40.0)
    write_trial(tmp_path / "run_b", False, 60.0)
    script = Path(__file__).parents[1] / "benchmarks" / "passage_progress.py"
    runs = [str(tmp_path / "run_a"), str(tmp_path / "run_b")]
    printed = subprocess.run(
        [sys.executable, str(script), *runs], capture_output=True, text=True, check=True
    ).stdout
    first, second = printed.split(f"== {runs[1]}")
    assert f"== {runs[0]}" in first
    assert "goal" in first and "failed" not in first
    assert "failed" in second and "goal" not in second
    # Each run's speed table counts its own decisions only, at 1 cm/s up the axis: the
    # 80 or 120 decisions' steps to the next one, less the first (y = 0.6 m, not inside).
    assert "0-5   |    78 | 1.00" in first and "0-5   |   118 | 1.00" in second


def test_the_readme_option_table_shows_every_presets_values():
    """The README's option table has a row for every MPPI option and a column for every
    preset, and each cell is that preset's value (as ``--help`` shows it), so the table
    cannot drift from ``PRESETS``."""
    from tensegrity_mpc.control.settings import MPPI_OPTION_NAMES, PRESETS

    def shown(value: float | bool | str) -> str:
        if isinstance(value, bool):
            return "on" if value else "off"
        return value if isinstance(value, str) else f"{value:g}"

    lines = (Path(__file__).parents[1] / "README.md").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| option | tuned |"))
    presets = [cell.strip() for cell in lines[start].strip("|").split("|")][1:-1]
    assert sorted(presets) == sorted(PRESETS)
    rows = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [cell.strip() for cell in line.strip("|").split(" | ")]
        rows[cells[0].strip("`").removeprefix("--").replace("-", "_")] = cells[1 : 1 + len(presets)]
    assert set(rows) == set(MPPI_OPTION_NAMES) - {"preset"}
    for name, values in rows.items():
        for preset, value in zip(presets, values, strict=True):
            assert value == shown(PRESETS[preset][name]), (name, preset)


def test_the_progress_bias_benchmark_takes_windows_by_the_start_com_s_x():
    """``benchmarks/progress_bias.py``: windows every ``every`` steps whose CoM starts in
    the x range, and none that would run past an episode's end."""
    benchmark = load_benchmark("progress_bias")
    steps = 200  # the CoM moves 1 cm a step along x, from x = 0
    end_caps = np.zeros((steps + 1, 6, 3))
    end_caps[..., 0] = 0.01 * np.arange(steps + 1)[:, None]
    dataset = dataset_of(end_caps)
    rows = benchmark.window_rows(dataset, history=2, steps=50, every=10, x_range=(0.5, 1.0))
    # Windows start at t = 1, 11, 21, ...; those at x in [0.5, 1.0] m: t = 51, 61, ..., 91.
    assert rows[:, 1].tolist() == [51, 61, 71, 81, 91]
    late = benchmark.window_rows(dataset, history=2, steps=50, every=10, x_range=(1.4, 2.0))
    assert late[:, 1].tolist() == [141]  # t = 151 would need steps past the episode's end


def test_the_progress_bias_benchmark_names_a_folder_that_is_no_dataset(tmp_path: Path):
    """A bad ``--dataset`` or ``--model`` gets one line and a non-zero exit, no traceback."""
    import subprocess
    import sys

    script = Path(__file__).parents[1] / "benchmarks" / "progress_bias.py"
    for arguments in (
        ["--dataset", str(tmp_path), "--model", f"a={tmp_path / 'none.pt'}"],
        ["--dataset", str(tmp_path), "--model", "bundled"],
    ):
        result = subprocess.run(
            [sys.executable, str(script), *arguments], capture_output=True, text=True
        )
        assert result.returncode != 0
        assert "Traceback" not in result.stderr
        assert result.stderr.strip().count("\n") == 0 and result.stderr.startswith("error:")


def test_the_chosen_plan_benchmark_sets_promised_beside_made_progress():
    """``benchmarks/chosen_plan_progress.py``: the progress each decision's plan predicted
    for the next decision against the progress made, over the decisions in the x range."""
    benchmark = load_benchmark("chosen_plan_progress")
    # The CoM moves 1 cm a decision while every plan promises 3 cm (and 1 cm more height).
    xs = 0.8 + 0.01 * np.arange(40)
    decisions = [
        {"com": [x, 0.0, 0.05], "predicted_com": [x + 0.03 + 0.001 * (k % 2), 0.0, 0.06]}
        for k, x in enumerate(xs)
    ]
    measured = benchmark.chosen_progress({"decisions": decisions}, (0.905, 0.995))
    assert measured["decisions"] == 9  # x = 0.91 ... 0.99
    assert measured["made"] == pytest.approx(1.0)
    assert measured["predicted"] == pytest.approx(3.0, abs=0.1)
    assert measured["height"] == pytest.approx(5.0)
    assert measured["predicted_height"] == pytest.approx(6.0)
    assert benchmark.chosen_progress({"decisions": decisions}, (2.0, 3.0)) is None


def test_the_dataset_progress_benchmark_reads_each_episode_s_first_and_last_com():
    """``benchmarks/dataset_progress.py``: per episode its simulated time and the CoM's x at
    its first and last observation."""
    benchmark = load_benchmark("dataset_progress")
    end_caps = np.zeros((101, 6, 3))
    end_caps[..., 0] = np.linspace(0.75, 1.25, 101)[:, None]
    dataset = dataset_of(end_caps, "configs/courses/low_clearance_entry.toml")
    [(name, course, seconds, first, last)] = benchmark.episode_rows(dataset, 0.01)
    assert name == "a/episode-000000.npz" and course.endswith("low_clearance_entry.toml")
    assert seconds == pytest.approx(1.0)
    assert (first, last) == (pytest.approx(0.75), pytest.approx(1.25))


def test_named_checkpoints_name_bare_paths_after_their_folder_and_refuse_a_name_twice():
    """``model.checkpoint.named_checkpoints``, shared by ``evaluate-model`` and
    ``benchmarks/progress_bias.py``."""
    from tensegrity_mpc.errors import UserError
    from tensegrity_mpc.model.checkpoint import named_checkpoints

    named = named_checkpoints(["a=runs/x/best.pt", "runs/model_block/best.pt", "plain.pt"])
    assert named == {
        "a": Path("runs/x/best.pt"),
        "model_block": Path("runs/model_block/best.pt"),
        "plain": Path("plain.pt"),
    }
    with pytest.raises(UserError, match="given twice"):
        named_checkpoints(["a=one.pt", "a=two.pt"])


def test_the_proposals_share_of_the_weights_never_exceeds_one():
    import torch

    from tensegrity_mpc.control.mppi_controller import proposal_share

    # float32 weights with nearly all the mass on the proposals: their float32 sum is
    # 1.0000001 (what the decisions of a fine-tuned model recorded before the fix).
    weights = torch.tensor([1e-9, 0.3333334, 0.3333334, 0.3333334], dtype=torch.float32)
    assert float(weights[-3:].sum()) > 1.0
    assert 0.999 < proposal_share(weights, 3) <= 1.0
    assert proposal_share(weights[1:], 3) == 1.0
    assert proposal_share(torch.tensor([0.25, 0.25, 0.5]), 1) == 0.5
    assert proposal_share(torch.zeros(3), 1) == 0.0
