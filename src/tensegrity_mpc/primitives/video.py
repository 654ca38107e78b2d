"""Render primitives to video."""

from __future__ import annotations

from pathlib import Path

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.primitives.runner import PrimitiveResult, execute
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.render import SimRenderer, VideoWriter

FRAME_PERIOD = 0.04  # s between video frames (25 frames per second)


def render_primitive_video(
    name: str, course_name: str, face: int, repeat: int, seed: int, out: Path
) -> list[PrimitiveResult]:
    """Run primitive ``name`` ``repeat`` times in a row and write a follow-camera MP4."""
    sim = TensegritySim(load_course(course_name), seed=seed, face=face)
    sim.reset()
    every = max(1, round(FRAME_PERIOD / sim.params.control_period))
    results = []
    with SimRenderer(sim) as renderer, VideoWriter(out, fps=1.0 / FRAME_PERIOD) as video:
        video.append(renderer.frame("follow"))
        counter = {"steps": 0}

        def on_step(observation, command) -> None:
            counter["steps"] += 1
            if counter["steps"] % every == 0:
                video.append(renderer.frame("follow"))

        for _ in range(repeat):
            results.append(execute(sim, name, on_step=on_step))
    return results
