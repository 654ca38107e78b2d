"""Offscreen rendering of a ``TensegritySim`` to images and MP4 video.

Headless machines need ``MUJOCO_GL=egl`` in the environment before MuJoCo is first
imported; the ``tensegrity-mpc`` command sets it when it is not set.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.io import atomic_output_path, temporary_path_beside
from tensegrity_mpc.sim.simulator import TensegritySim

CameraName = Literal["follow", "top"]
FOLLOW_DISTANCE = 1.3  # m from the robot's CoM
FOLLOW_ELEVATION = -25.0  # degrees
FOLLOW_AZIMUTH = 135.0  # degrees, fixed so that the ground's motion shows the robot's
TRACE_SEGMENTS = 25  # line segments per drawn plan
TRACE_WIDTH = 3.0  # pixels
TRACE_LIFT = 0.15  # m: traces are drawn this far above the predicted CoM
BEST_TRACE_COLOUR = np.array([0.1, 0.9, 0.2, 1.0], dtype=np.float32)  # RGBA
OTHER_TRACE_COLOUR = np.array([1.0, 0.75, 0.1, 0.6], dtype=np.float32)


class SimRenderer:
    """Renders frames of ``sim`` from a camera following the robot or from above."""

    def __init__(self, sim: TensegritySim, width: int = 640, height: int = 480) -> None:
        self.sim = sim
        self._renderer = mujoco.Renderer(sim.model, height=height, width=width)
        self._camera = mujoco.MjvCamera()
        self._options = mujoco.MjvOption()
        # Show the robot's motor housings (group 1) beside the default groups.
        self._options.geomgroup[1] = 1

    def _place_camera(self, camera: CameraName) -> None:
        cam = self._camera
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        if camera == "follow":
            com = geometry.robot_center_of_mass(self.sim.true_end_caps())
            cam.lookat[:] = com
            cam.distance = FOLLOW_DISTANCE
            cam.elevation = FOLLOW_ELEVATION
            cam.azimuth = FOLLOW_AZIMUTH
        elif camera == "top":
            xmin, xmax, ymin, ymax = self.sim.course.bounds
            cam.lookat[:] = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
            fovy = np.deg2rad(self.sim.model.vis.global_.fovy)
            aspect = self._renderer.width / self._renderer.height
            span = max(ymax - ymin, (xmax - xmin) / aspect)
            cam.distance = 0.55 * span / np.tan(fovy / 2)
            cam.elevation = -90.0
            cam.azimuth = 90.0
        else:
            raise ValueError(f"unknown camera {camera!r}; use 'follow' or 'top'")

    def frame(self, camera: CameraName = "follow", traces: np.ndarray | None = None) -> np.ndarray:
        """The current scene as an RGB image ``[height, width, 3]`` (uint8); ``traces``
        ``[k, T, 3]`` (m, world frame), if given, are drawn as lines over it, the first
        (the best plan) green, the others amber, ``TRACE_LIFT`` above the robot (as MuJoCo
        MPC draws its planner's traces)."""
        self._place_camera(camera)
        self._renderer.update_scene(self.sim.data, camera=self._camera, scene_option=self._options)
        if traces is not None:
            self._draw_traces(np.asarray(traces, dtype=float))
        return self._renderer.render().copy()

    def _draw_traces(self, traces: np.ndarray) -> None:
        scene = self._renderer.scene
        # Lifted above the robot: a 2 s plan moves the CoM a few centimetres, inside the body.
        points = traces[:, :: max(1, traces.shape[1] // TRACE_SEGMENTS)] + [0.0, 0.0, TRACE_LIFT]
        for rank, path in enumerate(points):
            colour = BEST_TRACE_COLOUR if rank == 0 else OTHER_TRACE_COLOUR
            for start, end in itertools.pairwise(path):
                if scene.ngeom >= scene.maxgeom:
                    return
                geom = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(
                    geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9),
                    colour,
                )  # fmt: skip
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, TRACE_WIDTH, start, end)
                scene.ngeom += 1

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SimRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an RGB image atomically."""
    import imageio.v3 as iio

    with atomic_output_path(path) as temporary:
        iio.imwrite(temporary, image, extension=".png")


class VideoWriter:
    """Writes frames to an MP4 atomically: the file appears complete, or not at all."""

    def __init__(self, path: Path, fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self._temporary = temporary_path_beside(self.path)
        self._writer = imageio.get_writer(
            self._temporary,
            format="FFMPEG",
            fps=fps,
            codec="libx264",
            quality=7,
            macro_block_size=8,
        )
        self.frames = 0

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)
        self.frames += 1

    def close(self, success: bool = True) -> None:
        """Finish the file; with ``success=False`` (or no frames) discard it."""
        self._writer.close()
        if success and self.frames:
            os.replace(self._temporary, self.path)
        else:
            self._temporary.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.close(success=exc_type is None)
