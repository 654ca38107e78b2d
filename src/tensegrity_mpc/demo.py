"""The simulation demo: the robot under a scripted, open-loop cable pattern.

Until the controllers exist this is what ``make demo`` runs: it shows the simulator (the
robot rolling face to face on a course) in a video, a top-down render and a course
picture. The pattern reels each cable in and out with a square wave; the phase order
below was picked in simulation because it rolls the robot forward.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from tensegrity_mpc import geometry
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.courses.picture import save_course_picture
from tensegrity_mpc.io import write_json_atomic
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.render import SimRenderer, VideoWriter, write_png

PATTERN_PERIOD = 4.0  # s, one full cycle of every cable
PATTERN_ORDER = (0, 5, 1, 3, 2, 4)  # cable reeled in first, second, ...


def scripted_command(time: float) -> np.ndarray:
    """Square-wave motor commands ``[6]`` in {-1, 1} at ``time`` (s)."""
    phases = np.zeros(6)
    phases[list(PATTERN_ORDER)] = np.arange(6) * 2.0 * np.pi / 6.0
    return np.sign(np.sin(2.0 * np.pi * time / PATTERN_PERIOD + phases))


def run_simulation_demo(
    course_name: str, seconds: float, seed: int, out: Path, fps: int = 25
) -> dict[str, Path]:
    """Simulate ``seconds`` on the course; write video, pictures and a summary to ``out``."""
    course = load_course(course_name)
    sim = TensegritySim(course, seed=seed)
    observation = sim.reset()
    start_pose = geometry.se2_pose(observation.end_caps)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "video": out / "demo.mp4",
        "top-down render": out / "top_down.png",
        "course picture": out / "course.png",
        "summary": out / "summary.json",
    }
    save_course_picture(course, paths["course picture"])
    steps = round(seconds / sim.params.control_period)
    steps_per_frame = max(1, round(1.0 / (fps * sim.params.control_period)))
    poses = [start_pose]
    with (
        SimRenderer(sim) as renderer,
        VideoWriter(
            paths["video"], fps=1.0 / (steps_per_frame * sim.params.control_period)
        ) as video,
        Progress(
            TextColumn("simulating and rendering"),
            BarColumn(),
            TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
            TimeRemainingColumn(),
        ) as progress,
    ):
        task = progress.add_task("demo", total=steps * sim.params.control_period)
        video.append(renderer.frame("follow"))
        for step in range(steps):
            observation = sim.step(scripted_command(sim.time))
            if (step + 1) % steps_per_frame == 0:
                video.append(renderer.frame("follow"))
                poses.append(geometry.se2_pose(observation.end_caps))
                progress.update(task, completed=(step + 1) * sim.params.control_period)
        write_png(paths["top-down render"], renderer.frame("top"))
    end_pose = geometry.se2_pose(observation.end_caps)
    write_json_atomic(
        paths["summary"],
        {
            "course": course.name,
            "seed": seed,
            "simulated_seconds": steps * sim.params.control_period,
            "resting_face": list(sim.faces()[sim.face]),
            "start_pose": start_pose.tolist(),
            "end_pose": end_pose.tolist(),
            "distance_travelled_m": float(np.linalg.norm(end_pose[:2] - start_pose[:2])),
        },
    )
    return paths
