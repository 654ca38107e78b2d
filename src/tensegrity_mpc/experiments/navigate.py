"""One navigation episode in MuJoCo: ``tensegrity-mpc navigate``.

Success: the CoM (in the plane) comes within the goal radius inside the course's time
limit. Leaving the bounds ends the episode as a failure. Writes ``result.json``,
``path.png`` (the path over the cost map), ``diagnostics.png`` (the episode over time,
``report.episode``) and, if asked, ``episode.mp4``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.settings import ORACLE_CONTROLLERS, MPPIOptions, MPPISettings
from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.controllers import (
    CONTROLLER_NAMES,
    build_controller,
    check_device,
)
from tensegrity_mpc.experiments.episode import drive
from tensegrity_mpc.interfaces import Decision, Observation
from tensegrity_mpc.io import atomic_output_path, check_output_folder, write_json_atomic
from tensegrity_mpc.sim import TensegritySim

__all__ = ["CONTROLLERS", "build_controller", "plot_path", "run_episode"]

CONTROLLERS = CONTROLLER_NAMES  # the bundled controllers' names (the registry may hold more)
VIDEO_FRAME_PERIOD = 0.1  # s of simulated time between video frames by default
VIDEO_FPS = 10.0  # frames per second of playback: real time at the default period
VIDEO_PERIOD_MAX = 60.0  # s of simulated time between frames (600 x real time)
CAMERAS = ("follow", "top")
VIDEO_TRACES = 8  # candidates' paths drawn over a video frame (more hide the robot)


def course_file(course_name: str) -> str | None:
    """The absolute path of a course given as a TOML file, ``None`` for a bundled name."""
    from tensegrity_mpc.courses.loader import known_course_names

    return None if course_name in known_course_names() else str(Path(course_name).resolve())


def run_episode(
    course_name: str,
    controller_name: str,
    out: Path,
    model_path: Path | None = None,
    seed: int = 0,
    video: bool = False,
    video_period: float = VIDEO_FRAME_PERIOD,
    time_limit: float | None = None,
    settings: MPPISettings | None = None,
    progress: Callable[[dict], None] | None = None,
    primitive_effects: str = "model",
    extra: dict | None = None,
    face: int | None = None,
    device: str = "cpu",
    traces: bool = True,
    camera: str = "follow",
    rerun: Path | None = None,
) -> dict:
    """Run one episode; write its results into ``out``; return ``result.json``'s contents
    (``extra`` is added to them). ``result.json`` is written last: it marks a finished run.
    ``face``: the side face the robot starts on (index into ``TensegritySim.faces()``);
    ``None`` lets the seed choose it. ``device``: where the GNN runs (``cpu``, ``cuda``).
    ``traces``: draw the MPPI candidates' predicted CoM paths over the video; ``camera``:
    ``follow`` (behind the robot) or ``top`` (the whole course from above, which walls do
    not hide). ``rerun``: also record the episode into this ``.rrd`` file
    (``report.rerun_recording``; needs the ``rerun`` extra)."""
    torch.set_num_threads(max(1, torch.get_num_threads()))
    if not 0 < video_period <= VIDEO_PERIOD_MAX:
        raise UserError(
            f"--video-period must be in (0, {VIDEO_PERIOD_MAX:g}] s, got {video_period}"
        )
    check_device(device)
    check_output_folder(out)  # before the episode, not after it (also for experiment trials)
    if camera not in CAMERAS:
        raise UserError(f"--camera must be {' or '.join(CAMERAS)}, got {camera!r}")
    course = load_course(course_name)
    settings = settings or MPPIOptions().settings()  # the default preset (tuned)
    cost_map = CostMap.from_settings(course, settings)
    if not math.isfinite(cost_map.value_at(course.start.x, course.start.y)):
        raise UserError(
            f"course {course.name}: the goal is unreachable from the start on the cost map"
        )
    sim = TensegritySim(course, seed=seed, face=face)
    if face is not None and not 0 <= face < len(sim.faces()):
        raise UserError(f"--face must be in [0, {len(sim.faces())}), got {face}")
    observation = sim.reset()
    controller = build_controller(
        controller_name, course, sim, model_path, seed, settings, primitive_effects, device
    )
    controller.reset(observation)
    limit = course.time_limit if time_limit is None else min(time_limit, course.time_limit)
    goal = np.array([course.goal.x, course.goal.y])
    path = [geometry.robot_center_of_mass(observation.end_caps)[:2]]
    modes: list[str] = []
    solve_times: list[float] = []
    renderer = writer = None
    if video:
        from tensegrity_mpc.sim.render import SimRenderer, VideoWriter

        renderer = SimRenderer(sim)
        writer = VideoWriter(out / "episode.mp4", fps=VIDEO_FPS)
        writer.append(renderer.frame(camera))
    # A longer period plays faster than real time (0.5 s: 5x) and renders fewer frames.
    frame_every = max(1, round(video_period / sim.params.control_period))

    recording = None
    if rerun is not None:
        from tensegrity_mpc.report.rerun_recording import EpisodeRecording

        recording = EpisodeRecording(rerun, course, cost_map, sim.params.control_period)
    latest = {"observation": observation}
    decisions: list[dict] = []  # one entry per planned decision (an MPPI or A* solve)

    def record(observation: Observation, command: np.ndarray, decision: Decision) -> None:
        latest["observation"] = observation
        modes.append(decision.mode)
        path.append(geometry.robot_center_of_mass(observation.end_caps)[:2])
        if writer is not None and len(modes) % frame_every == 0:
            # The plan being executed, if any: its best VIDEO_TRACES candidates.
            plans = decision.plans[:VIDEO_TRACES] if traces and decision.plans is not None else None
            writer.append(renderer.frame(camera, traces=plans))
        if recording is not None:
            recording.step(sim.time, sim.true_end_caps(), command, sim.cable_tensions())

    def decided(decision: Decision) -> None:
        if recording is not None:
            recording.decision(sim.time, decision)
        if decision.solve_time is not None:
            solve_times.append(decision.solve_time)
            decisions.append(decision_record(latest["observation"], decision))

    def report(decision: Decision) -> None:
        if progress is not None:
            progress(
                {
                    "time": sim.time,
                    "distance": float(np.linalg.norm(path[-1] - goal)),
                    "solve_ms": 1000 * solve_times[-1] if solve_times else None,
                    "mode": decision.mode,
                }
            )

    begin = time.perf_counter()
    finished = False
    try:
        end = drive(
            sim,
            controller,
            observation,
            time_up=lambda: sim.time >= limit - 1e-9,
            on_decision=decided,
            after_step=record,
            after_decision=report,
        )
        finished = True
    finally:
        if writer is not None:
            writer.close()
            renderer.close()
        if recording is not None:
            recording.close(keep=finished)  # an interrupted episode leaves no recording
    success, reason = end.success, end.reason
    path_array = np.array(path)
    result = {
        "course": course.name,
        # A course from a file (not a bundled name): where it was, so that a report can
        # draw it again.
        "course_file": course_file(course_name),
        "controller": controller_name,
        "model": str(model_path)
        if model_path
        else ("bundled" if controller_name not in ORACLE_CONTROLLERS else None),
        "seed": seed,
        "face": sim.face,
        "success": success,
        "end_reason": reason,
        "time": sim.time,
        "time_limit": limit,
        "path_length": float(np.linalg.norm(np.diff(path_array, axis=0), axis=1).sum()),
        "final_distance_to_goal": float(np.linalg.norm(path_array[-1] - goal)),
        "start_cost_to_go": cost_map.value_at(course.start.x, course.start.y),
        "modes": modes,
        "mode_counts": {mode: modes.count(mode) for mode in sorted(set(modes))},
        "solve_times": solve_times,
        "median_solve_ms": 1000 * float(np.median(solve_times)) if solve_times else None,
        "wall_time": time.perf_counter() - begin,
        "mppi_settings": settings.__dict__,
        "stall_releases": getattr(controller, "releases", 0),
        "primitive_effects": primitive_effects if controller_name.startswith("astar") else None,
        "device": device,
        "decisions": with_prediction_errors(decisions, path_array, sim.params.control_period),
        "path": path_array[:: max(1, len(path_array) // 2000)].tolist(),
        **(extra or {}),
    }
    out.mkdir(parents=True, exist_ok=True)
    stale_video = out / "episode.mp4"
    if not video and stale_video.exists():
        stale_video.unlink()  # an earlier run's, not this one's: it must not sit beside it
    plot_path(course, cost_map, path_array, out / "path.png", success)
    from tensegrity_mpc.report.episode import plot_diagnostics

    plot_diagnostics(result, modes, sim.params.control_period, goal, out / "diagnostics.png")
    write_json_atomic(out / "result.json", result)
    return result


def decision_record(observation: Observation, decision: Decision) -> dict:
    """What a planned decision saw and predicted: the time (s), the CoM (m), heading (rad)
    and height, the mode and solve time, the best candidate's predicted CoM once the
    decision's commands are done (m), its cost by term (m) and, with proposals, the share
    of the weight on them."""
    com = geometry.robot_center_of_mass(observation.end_caps)
    predicted = None
    if decision.plans is not None and len(decision.commands) <= decision.plans.shape[1]:
        predicted = decision.plans[0, len(decision.commands) - 1].tolist()
    return {
        "time": observation.time,
        "steps": len(decision.commands),
        "mode": decision.mode,
        "solve_ms": 1000 * decision.solve_time,
        "com": com.tolist(),
        "heading": float(geometry.heading_angle(observation.end_caps)),
        "predicted_com": predicted,
        "costs": decision.costs,
        "proposal_weight": decision.proposal_weight,
    }


def with_prediction_errors(decisions: list[dict], path: np.ndarray, period: float) -> list[dict]:
    """``decisions`` with ``prediction_error`` (m, in the plane): how far the CoM ended up
    from where the best candidate predicted it, once each decision's commands were done
    (``None`` where the episode ended first or nothing was predicted)."""
    for entry in decisions:
        end = round(entry["time"] / period) + entry["steps"]
        error = None
        if entry["predicted_com"] is not None and end < len(path):
            error = float(np.linalg.norm(np.asarray(entry["predicted_com"][:2]) - path[end]))
        entry["prediction_error"] = error
    return decisions


def plot_path(
    course: Course, cost_map: CostMap, path: np.ndarray, out: Path, success: bool
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tensegrity_mpc.control.picture import draw_cost_map
    from tensegrity_mpc.courses.picture import draw_course

    figure, axes = plt.subplots(figsize=(8.5, 6), dpi=110)
    draw_cost_map(cost_map, axes, figure)
    draw_course(course, axes, over_cost_map=True)
    axes.plot(path[:, 0], path[:, 1], color="tab:red", lw=1.5, label="CoM path")
    axes.set_title(f"{course.name}: {'success' if success else 'failure'}")
    axes.legend(loc="upper left", bbox_to_anchor=(1.25, 1.0), fontsize="small")
    figure.tight_layout()
    with atomic_output_path(out) as temporary:
        figure.savefig(temporary, format="png")
    plt.close(figure)
