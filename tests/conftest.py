"""Shared fixtures: real MuJoCo, tiny sizes."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim


@pytest.fixture
def flat_sim() -> TensegritySim:
    sim = TensegritySim(load_course("flat"), seed=0, face=0)
    sim.reset()
    return sim


def course_text(**overrides: str) -> str:
    """A valid course file; ``overrides`` replace whole sections by name."""
    sections = {
        "top": 'name = "test"\ntime_limit = 60.0\nbounds = [-1.0, 3.0, -1.0, 1.0]\n',
        "start": "[start]\nx = 0.0\ny = 0.0\nheading = 0.0\n",
        "goal": "[goal]\nx = 2.0\ny = 0.0\nradius = 0.3\n",
        "boxes": (
            '[[boxes]]\nname = "wall"\nkind = "wall"\ncenter = [1.0, 0.0, 0.2]\n'
            "half_size = [0.05, 0.3, 0.2]\neuler = [0.0, 0.0, 0.0]\n"
        ),
    }
    sections.update(overrides)
    return "\n".join(sections.values())


def collection_settings(**changes):
    """Dataset collection settings for tests: two tiny primitive episodes, ``changes``
    replacing any field."""
    from tensegrity_mpc.data.manifest import CollectionSettings

    values = dict(
        controller="primitives",
        courses=["flat", "incline_random"],
        episodes=2,
        seed=0,
        episode_duration=2.0,
        end_cap_noise=0.001,
        rest_length_noise=0.0005,
    )
    values.update(changes)
    return CollectionSettings(**values)


def noiseless_settings(**changes):
    """``collection_settings`` without observation noise (exact states: planning and
    held-out data), ``changes`` replacing any field."""
    return collection_settings(**{"end_cap_noise": 0.0, "rest_length_noise": 0.0, **changes})


def noiseless_dataset(tmp_path_factory, name: str, **changes) -> Path:
    """A dataset collected with ``noiseless_settings(**changes)`` into a new temporary
    folder ``name`` (for module-scoped fixtures)."""
    from tensegrity_mpc.data.collect import collect

    out = tmp_path_factory.mktemp(name) / "data"
    collect(noiseless_settings(**changes), out)
    return out


@dataclass
class CliResult:
    """What a run of the command printed and returned (as ``subprocess.CompletedProcess``)."""

    returncode: int
    stdout: str
    stderr: str


def run_cli(*arguments: str) -> CliResult:
    """Run ``tensegrity-mpc ARGUMENTS`` in this process (Typer's ``CliRunner``: no new
    interpreter to start); an exception the command did not handle is returned as a
    traceback on stderr with status 1, as a real process would show it."""
    import traceback

    from typer.testing import CliRunner

    from tensegrity_mpc.cli import app

    result = CliRunner().invoke(app, list(arguments))
    stderr = result.stderr
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        stderr += "".join(traceback.format_exception(result.exception))
    return CliResult(result.exit_code, result.stdout, stderr)


def hybrid_settings_recorded(
    out, *options: str, course: str = "flat", time_limit: str = "0.5"
) -> dict:
    """The ``mppi_settings`` that a short hybrid ``navigate`` (8 samples, no video) with
    the extra ``options`` records in ``out/result.json``; the run must succeed."""
    import json

    result = run_cli(
        "navigate", "--course", course, "--controller", "hybrid", "--samples", "8",
        *options, "--time-limit", time_limit, "--no-video", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return json.loads((out / "result.json").read_text())["mppi_settings"]


def assert_option_refused(out, flag: str, value: str, message: str) -> None:
    """``navigate --controller hybrid FLAG VALUE`` exits 2 with ``message`` in one line, no
    traceback, and writes nothing to ``out``."""
    refused = run_cli(
        "navigate", "--course", "flat", "--controller", "hybrid", flag, value, "--out", str(out)
    )
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert message in refused.stderr
    assert not out.exists()


def navigate_result(out: Path, *arguments: str) -> dict:
    """Run ``tensegrity-mpc navigate ARGUMENTS --no-video --out OUT``, check that it
    succeeded, and return its ``result.json``."""
    import json

    result = run_cli("navigate", *arguments, "--no-video", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return json.loads((out / "result.json").read_text())


def run_cli_process(*arguments: str):
    """Run ``python -m tensegrity_mpc ARGUMENTS`` in a new process (for what needs one:
    the entry point itself, signals, several processes)."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "tensegrity_mpc", *arguments],
        capture_output=True,
        text=True,
        check=False,
    )


def resting_model_state(model, course, samples: int, shift=0.0, dtype=None):
    """The GNN's state of the robot at rest on ``course`` (seed 0, face 0), moved by
    ``shift`` (m), repeated ``samples`` times, in ``dtype`` (default float32)."""
    import numpy as np
    import torch

    from tensegrity_mpc.model.dynamics import state_from_history
    from tensegrity_mpc.sim import resting_observations

    first, second = resting_observations(course, 0, 0)
    caps = np.stack([first.end_caps, second.end_caps]) + shift
    return state_from_history(
        caps[None].repeat(samples, 0),
        np.repeat(second.rest_lengths[None], samples, 0),
        np.zeros((samples, 1, 6)),
        model.config.command_history,
        model.dt,
        dtype=dtype or torch.float32,
    )


def untrained_model_and_batch(sampler, calls: int):
    """A fresh GNN (seeded) with its normalisers accumulated from ``sampler``'s batches, and
    one training batch of ``calls`` calls: what a loss term's test weighs."""
    import numpy as np
    import torch

    from tensegrity_mpc.model.dynamics import GNNModel
    from tensegrity_mpc.model.train import accumulate_normalizers
    from tensegrity_mpc.robot import RobotParameters

    torch.manual_seed(0)
    model = GNNModel(sampler.config.model, RobotParameters())
    accumulate_normalizers(model, sampler, sampler.config)
    return model, sampler.random_batch(np.random.default_rng(1), calls=calls)
