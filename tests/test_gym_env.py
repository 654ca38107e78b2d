"""The Gymnasium environment ``tensegrity_mpc/Navigate-v0``: real MuJoCo, short episodes."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tensegrity_mpc  # noqa: F401  (registers the environment)
from tensegrity_mpc.envs import ENV_ID
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.primitives import PrimitiveRunner


@pytest.mark.parametrize("local_map", [False, True])
def test_the_environment_passes_gymnasiums_checker(local_map: bool):
    env = gymnasium.make(ENV_ID, course="flat_obstacles", local_map=local_map)
    check_env(env.unwrapped, skip_render_check=True)
    size = 32 + (81 if local_map else 0)
    assert env.observation_space.shape == (size,)
    assert env.action_space.shape == (6,)
    env.close()


def test_one_seed_gives_one_episode_over_50_steps():
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (50, 6)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = gymnasium.make(ENV_ID, course="flat_obstacles", control_periods=5)
        observation, _ = env.reset(seed=11)
        trace = [observation]
        for action in actions:
            observation, reward, terminated, truncated, _ = env.step(action)
            trace.append(np.append(observation, reward))
            assert not terminated and not truncated
        runs.append(trace)
        env.close()
    for first, second in zip(*runs, strict=True):
        np.testing.assert_array_equal(first, second)
    other = gymnasium.make(ENV_ID, course="flat_obstacles")
    different = [other.reset(seed=seed)[0] for seed in range(6)]
    assert len({tuple(o.round(6)) for o in different}) > 1, "seeds choose different faces"


def roll(name: str) -> float:
    """The summed reward of one primitive run to its end on ``flat`` (goal 2 m ahead)."""
    env = gymnasium.make(ENV_ID, course="flat", control_periods=1)
    env.reset(seed=0, options={"face": 0})
    sim = env.unwrapped.sim
    runner = PrimitiveRunner(name)
    runner.start(sim.observation())
    total = 0.0
    while not runner.done:
        command = runner.command(sim.observation())
        if runner.done:
            break
        _, reward, terminated, truncated, _ = env.step(command.astype(np.float32))
        total += reward
        assert not terminated and not truncated
    env.close()
    return total


def test_a_roll_towards_the_goal_is_rewarded_and_one_away_is_charged():
    towards, away = roll("roll_forward"), roll("roll_backward")
    assert towards > 0.1, towards  # a roll covers about 0.21 m
    assert away < -0.1, away


def test_bad_arguments_are_refused_with_a_clear_error():
    with pytest.raises(UserError, match="unknown course 'atlantis'"):
        gymnasium.make(ENV_ID, course="atlantis")
    with pytest.raises(ValueError, match="control_periods must be a whole number >= 1"):
        gymnasium.make(ENV_ID, control_periods=0)
    from tensegrity_mpc.envs.navigate import NavigateEnv

    with pytest.raises(ValueError, match="render_mode must be None or 'rgb_array'"):
        NavigateEnv(render_mode="depth_array")
    env = gymnasium.make(ENV_ID, course="flat")
    with pytest.raises(RuntimeError, match="call reset"):
        env.unwrapped.step(np.zeros(6))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="an action is 6 cable commands, got shape"):
        env.unwrapped.step(np.zeros(5))
    with pytest.raises(ValueError, match="within \\[-1, 1\\]"):
        env.unwrapped.step(np.full(6, 1.5))
    with pytest.raises(ValueError, match="within \\[-1, 1\\]"):
        env.unwrapped.step(np.full(6, np.nan))
    env.close()


def test_random_variants_change_with_the_seed_and_repeat_with_it():
    env = gymnasium.make(ENV_ID, course="narrow_passage_random")
    boxes = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        boxes.append(env.unwrapped.course.boxes[0].center)
    assert boxes[0] == boxes[2] and boxes[0] != boxes[1]
    env.close()


def test_the_episode_ends_at_the_time_limit_and_renders_frames():
    env = gymnasium.make(
        ENV_ID, course="flat", time_limit=0.3, control_periods=10, render_mode="rgb_array"
    )
    env.reset(seed=0)
    ends = [env.step(np.zeros(6, dtype=np.float32))[3] for _ in range(3)]
    assert ends == [False, False, True]
    assert env.unwrapped.sim.time == pytest.approx(0.3)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    env.close()


def test_several_processes_step_a_vector_of_environments():
    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, course="flat", control_periods=5)] * 2
    )
    observations, _ = envs.reset(seed=[3, 4])
    assert observations.shape == (2, 32)
    for _ in range(5):
        observations, rewards, _, _, _ = envs.step(np.zeros((2, 6), dtype=np.float32))
    assert observations.shape == (2, 32) and rewards.shape == (2,)
    envs.close()


def test_the_ppo_example_trains_a_few_hundred_steps(tmp_path):
    pytest.importorskip("stable_baselines3")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "examples" / "train_ppo.py"
    spec = importlib.util.spec_from_file_location("train_ppo", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    code = example.main(
        [
            "--steps",
            "300",
            "--report-every",
            "100",
            "--episode-seconds",
            "1",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert (tmp_path / "policy.zip").stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["policy.zip"], "nothing half-written"


def test_navigate_records_an_episode_for_rerun_and_it_reads_back(tmp_path):
    pytest.importorskip("rerun")
    from conftest import run_cli
    from rerun.chunk import RrdReader

    recording = tmp_path / "episode.rrd"
    result = run_cli(
        "navigate",
        "--course",
        "flat_obstacles",
        "--controller",
        "mppi",
        "--preset",
        "tuned",
        "--samples",
        "8",
        "--time-limit",
        "1",
        "--out",
        str(tmp_path / "run"),
        "--rerun",
        str(recording),
    )
    assert result.returncode == 0, result.stderr
    chunks = list(RrdReader(recording).stream())
    entities = {chunk.entity_path for chunk in chunks}
    expected = {
        "/course/boxes",
        "/course/goal",
        "/cost_map",
        "/robot/rods",
        "/robot/cables",
        "/robot/end_caps",
        "/robot/com_path",
        "/planner/mode",
        "/planner/solve_ms",
        "/planner/candidates",
        "/planner/best",
        *(f"/plots/commands/cable_{k}" for k in range(6)),
        *(f"/plots/tensions/cable_{k}" for k in range(9)),
    }
    assert expected <= entities, expected - entities
    rods = [chunk for chunk in chunks if chunk.entity_path == "/robot/rods"]
    assert sum(chunk.num_rows for chunk in rods) == 20, "every 50 ms of the 1 s episode"
    solves = [chunk for chunk in chunks if chunk.entity_path == "/planner/candidates"]
    assert sum(chunk.num_rows for chunk in solves) == 2, "a solve every 0.5 s"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.rrd", "run"]


def test_a_bad_rerun_path_is_refused_before_the_episode(tmp_path):
    pytest.importorskip("rerun")
    from conftest import run_cli

    for path, message in (
        (tmp_path / "episode.mp4", "must end in .rrd"),
        (tmp_path / "missing" / "episode.rrd", "does not exist"),
    ):
        result = run_cli(
            "navigate", "--course", "flat", "--controller", "mppi", "--out",
            str(tmp_path / "run"), "--rerun", str(path),
        )  # fmt: skip
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_an_interrupted_episode_leaves_no_recording(tmp_path, monkeypatch):
    pytest.importorskip("rerun")
    from tensegrity_mpc.control.settings import MPPIOptions
    from tensegrity_mpc.experiments.navigate import run_episode
    from tensegrity_mpc.sim import TensegritySim

    original, calls = TensegritySim.step, {"count": 0}

    def failing_step(self, command):
        calls["count"] += 1
        if calls["count"] > 30:
            raise RuntimeError("interrupted")
        return original(self, command)

    monkeypatch.setattr(TensegritySim, "step", failing_step)
    with pytest.raises(RuntimeError, match="interrupted"):
        run_episode(
            "flat",
            "mppi",
            tmp_path / "run",
            time_limit=1.0,
            settings=MPPIOptions(samples=4).settings(),
            rerun=tmp_path / "episode.rrd",
        )
    assert list(tmp_path.glob("*.rrd*")) == [] and not any(tmp_path.glob(".*"))


def test_a_course_file_of_ones_own_is_an_environment(tmp_path):
    from conftest import course_text

    path = tmp_path / "mine.toml"
    path.write_text(course_text())
    env = gymnasium.make(ENV_ID, course=str(path), control_periods=5)
    observation, info = env.reset(seed=0)
    assert info["course"] == "test" and observation.shape == (32,)
    assert info["distance_to_goal"] == pytest.approx(2.0, abs=0.05)
    env.close()
