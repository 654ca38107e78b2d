"""Exploration in controller data collection: MPPI's own candidates, played whole."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_cli

from tensegrity_mpc.control.exploration import EXPLORE_MODE, Exploration, mppi_controller_of
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.data.episode import load_episode
from tensegrity_mpc.data.manifest import MANIFEST_NAME, read_manifest
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.sim import TensegritySim


def mppi_on_flat(seed: int = 0):
    course = load_course("flat")
    sim = TensegritySim(course, seed=0)
    sim.reset()
    settings = MPPISettings(samples=8, horizon=1.0, stall_time=20.0)
    return build_controller("mppi", course, sim, None, seed, settings), sim.observation()


def test_an_explored_decision_plays_one_of_that_solves_candidates_whole():
    inner, observation = mppi_on_flat()
    explorer = Exploration(inner, 1.0, seed=3)
    explorer.reset(observation)
    decision = explorer.next_commands(observation)
    assert decision.mode == EXPLORE_MODE and decision.solve_time > 0
    mppi = mppi_controller_of(inner).mppi
    candidates = mppi.knots_to_steps(mppi.last.samples).numpy().astype(float)  # [M, T, 6]
    assert decision.commands.shape == candidates.shape[1:] == (100, 6), "the whole 1 s horizon"
    matches = [
        k for k, candidate in enumerate(candidates) if np.array_equal(candidate, decision.commands)
    ]
    assert matches, "the commands are one of the solve's candidates, as they are"
    assert not torch.any(mppi.nominal), "the warm start is dropped after a candidate"
    assert explorer.explored == 1


def test_without_the_draw_the_decisions_are_the_controllers_own():
    plain, observation = mppi_on_flat(seed=5)
    wrapped, _ = mppi_on_flat(seed=5)
    explorer = Exploration(wrapped, 1e-12, seed=3)
    plain.reset(observation)
    explorer.reset(observation)
    for _ in range(2):
        ours, theirs = explorer.next_commands(observation), plain.next_commands(observation)
        assert ours.mode == theirs.mode == "mppi"
        np.testing.assert_array_equal(ours.commands, theirs.commands)
    assert explorer.explored == 0


def test_only_mppi_decisions_are_explored_and_bad_probabilities_are_refused():
    inner, observation = mppi_on_flat()

    class Turning:
        """A controller that turns (a primitive, not MPPI), with an MPPI inside."""

        name = "turning"

        def __init__(self) -> None:
            self.inner = inner

        def reset(self, observation) -> None:
            pass

        def next_commands(self, observation):
            from tensegrity_mpc.interfaces import Decision

            return Decision(np.zeros((5, 6)), "cw")

    explorer = Exploration(Turning(), 1.0, seed=0)
    explorer.reset(observation)
    assert explorer.next_commands(observation).mode == "cw"
    for probability in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match="probability"):
            Exploration(inner, probability, seed=0)
    with pytest.raises(ValueError, match="no MPPI"):
        mppi_controller_of(object())


def test_collect_explores_records_the_setting_and_refuses_bad_values(tmp_path: Path):
    out = tmp_path / "explored"
    common = ["--courses", "flat", "--episodes", "1", "--duration", "1.2", "--samples", "4"]
    common += ["--horizon", "1", "--preset", "tuned", "--out", str(out)]
    result = run_cli("collect", "--controller", "mppi", "--explore", "1", *common)
    assert result.returncode == 0, result.stderr
    episode = load_episode(out / "episode-000000.npz")
    assert episode.mode_names == [EXPLORE_MODE] and episode.steps == 120
    assert read_manifest(out).settings.explore == 1.0
    # A resume with other exploration would mix two datasets in one folder.
    result = run_cli("collect", "--controller", "mppi", *common)
    assert result.returncode != 0 and "different explore" in result.stderr
    for bad in (["--explore", "1.5"], ["--explore", "-0.1"]):
        fresh = tmp_path / "bad"
        result = run_cli("collect", "--controller", "mppi", *bad, *common[:-1], str(fresh))
        assert result.returncode != 0 and "explore" in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and not fresh.exists()
    result = run_cli("collect", "--explore", "0.5", *common[:-1], str(tmp_path / "p"))
    assert result.returncode != 0 and "primitives controller has none" in result.stderr
    assert not (tmp_path / "p").exists()


def test_a_manifest_from_before_exploration_reads_as_none(tmp_path: Path):
    out = tmp_path / "old"
    result = run_cli(
        "collect", "--courses", "flat", "--episodes", "1", "--duration", "0.2", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
    path = out / MANIFEST_NAME
    data = json.loads(path.read_text())
    del data["settings"]["explore"]
    path.write_text(json.dumps(data))
    assert read_manifest(out).settings.explore == 0.0
    # ... and the same command resumes it: nothing to do, no refusal.
    result = run_cli(
        "collect", "--courses", "flat", "--episodes", "1", "--duration", "0.2", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
