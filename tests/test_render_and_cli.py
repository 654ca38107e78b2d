"""Rendering to PNG and MP4, the demo, and the command line (real MuJoCo, tiny sizes)."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import run_cli, run_cli_process

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.render import SimRenderer, VideoWriter, write_png


@pytest.fixture
def renderer():
    sim = TensegritySim(load_course("flat_obstacles"), seed=0, face=0)
    sim.reset()
    with SimRenderer(sim, width=160, height=120) as renderer:
        yield renderer


def test_frames_from_both_cameras(renderer, tmp_path: Path):
    follow, top = renderer.frame("follow"), renderer.frame("top")
    assert follow.shape == top.shape == (120, 160, 3) and follow.dtype == np.uint8
    assert not np.array_equal(follow, top)
    # The top-down view shows the green goal marker.
    green = (top[..., 1] > 150) & (top[..., 0] < 120) & (top[..., 2] < 120)
    assert green.sum() > 5
    path = tmp_path / "frame.png"
    write_png(path, follow)
    np.testing.assert_array_equal(iio.imread(path), follow)
    with pytest.raises(ValueError, match="unknown camera"):
        renderer.frame("side")


def test_video_is_written_atomically(renderer, tmp_path: Path):
    path = tmp_path / "clip.mp4"
    with VideoWriter(path, fps=10) as video:
        for _ in range(5):
            renderer.sim.step(np.ones(6))
            video.append(renderer.frame())
        assert not path.exists(), "nothing under the final name until finished"
    assert path.stat().st_size > 0
    assert len(iio.imread(path, index=None)) == 5
    assert not list(tmp_path.glob(".*partial*"))


def test_an_aborted_video_leaves_nothing(renderer, tmp_path: Path):
    path = tmp_path / "clip.mp4"
    with pytest.raises(RuntimeError), VideoWriter(path, fps=10) as video:
        video.append(renderer.frame())
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_courses_list_and_show(tmp_path: Path):
    listed = run_cli("courses", "list")
    assert listed.returncode == 0
    assert "obstacle_course_3d" in listed.stdout and "evaluation only" in listed.stdout
    assert "incline_random" in listed.stdout
    picture = tmp_path / "incline.png"
    shown = run_cli("courses", "show", "incline", "--out", str(picture))
    assert shown.returncode == 0, shown.stderr
    assert "steepest ramp 5.0 degrees" in shown.stdout
    assert iio.imread(picture).ndim == 3


def test_unknown_course_on_the_cli_lists_known_ones():
    result = run_cli("courses", "show", "atlantis")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "error: unknown course 'atlantis'; known courses: flat, flat_obstacles, incline, "
        "low_clearance, narrow_passage, obstacle_course_3d, rough, rough_hill, "
        "flat_obstacles_random, incline_random, narrow_passage_random, low_clearance_random, "
        "rough_random"
    )


def test_demo_writes_video_pictures_and_summary(tmp_path: Path):
    out = tmp_path / "demo"
    result = run_cli("demo", "--seconds", "0.5", "--out", str(out), "--fps", "10")
    assert result.returncode == 0, result.stderr
    for name in ("demo.mp4", "top_down.png", "course.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulated_seconds"] == pytest.approx(0.5)
    assert str(out / "demo.mp4") in result.stdout


def test_demo_refuses_an_output_path_that_is_a_file(tmp_path: Path):
    target = tmp_path / "taken"
    target.write_text("keep me")
    result = run_cli("demo", "--seconds", "0.1", "--out", str(target))
    assert result.returncode == 2
    assert result.stderr.strip() == f"error: output folder {target} is a file"
    assert target.read_text() == "keep me"


def test_robot_command_prints_parameters_with_units_and_sources():
    # In a process of its own: the entry point (python -m tensegrity_mpc) is tested here.
    result = run_cli_process("robot")
    assert result.returncode == 0
    assert "rod_length" in result.stdout and "paper: three identical 33 cm rods" in result.stdout
    assert "at rest: 0.20" in result.stdout


def test_plan_traces_are_drawn_over_a_frame(renderer):
    """``frame(traces=...)`` draws predicted CoM paths (MuJoCo MPC style) over the scene."""
    plain = renderer.frame("follow")
    centre = renderer.sim.true_end_caps().mean(axis=0)
    along = np.linspace(0.0, 1.0, 50)[:, None]
    traces = np.stack(
        [centre + along * [0.5 * np.cos(a), 0.5 * np.sin(a), 0.0] for a in (0.0, 1.0, 2.0)]
    )
    drawn = renderer.frame("follow", traces=traces)
    assert drawn.shape == plain.shape
    assert (drawn != plain).any(axis=-1).sum() > 200, "the lines show"
    assert np.array_equal(renderer.frame("follow"), plain), "and leave the next frame alone"


def test_an_mppi_decision_carries_its_best_predicted_paths():
    from tensegrity_mpc.control.mppi_controller import TRACE_PLANS, MPPIController
    from tensegrity_mpc.control.settings import MPPISettings
    from tensegrity_mpc.model.bundled import bundled_model_path
    from tensegrity_mpc.model.checkpoint import load_model
    from tensegrity_mpc.model.dynamics import GNNDynamics
    from tensegrity_mpc.sim import TensegritySim

    course = load_course("flat")
    sim = TensegritySim(course, seed=0, face=0)
    observation = sim.reset()
    model, _ = load_model(bundled_model_path())
    settings = MPPISettings(samples=16, horizon=1.0)
    controller = MPPIController(course, GNNDynamics(model, course, 16), settings)
    controller.reset(observation)
    decision = controller.next_commands(observation)
    assert TRACE_PLANS > 16  # all 16 candidates, best first
    assert decision.plans.shape == (16, 100, 3)
    weights = controller.mppi.last.weights
    best = int(weights.argmax())
    expected = controller.mppi.last.states.end_caps[best].mean(dim=-2).numpy()
    np.testing.assert_allclose(decision.plans[0], expected, atol=1e-6)
    # Their importance weights, in the same order (largest first).
    np.testing.assert_allclose(
        decision.plan_weights, np.sort(weights.numpy())[::-1], rtol=1e-6, atol=1e-12
    )


def test_navigate_films_from_above_when_asked(tmp_path: Path):
    out = tmp_path / "top"
    result = run_cli(
        "navigate", "--course", "narrow_passage", "--controller", "astar-reverse",
        "--primitive-effects", "table", "--time-limit", "0.3", "--video", "--camera", "top",
        "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    frames = iio.imread(out / "episode.mp4")
    assert frames.shape[0] >= 3 and frames.shape[-1] == 3
    bad = run_cli(
        "navigate", "--course", "flat", "--controller", "mppi", "--video", "--camera", "side",
        "--out", str(tmp_path / "bad"),
    )  # fmt: skip
    assert bad.returncode == 2 and "--camera must be follow or top, got 'side'" in bad.stderr
    assert not (tmp_path / "bad").exists()
