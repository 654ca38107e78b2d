"""An episode as a Rerun recording (``navigate --rerun FILE.rrd``), to scrub through in the
Rerun viewer (``rerun FILE.rrd``). Needs the ``rerun`` extra (``rerun-sdk``).

One timeline, ``sim_time`` (s). Entities:

- ``course/boxes`` (static): walls, ceilings, ramps and floors as oriented boxes;
  ``course/goal`` (static) the goal region; ``cost_map`` (static) the wavefront cost-to-go
  as an image (dark: near the goal; grey: blocked);
- ``robot/rods``, ``robot/cables`` (actuated cables, red when taut, then the 3 passive
  tendons), ``robot/end_caps``: every ``RECORD_PERIOD`` s;
- ``robot/com_path``: the CoM path so far, at every decision;
- ``plots/commands/cable_K`` and ``plots/tensions/cable_K`` (N): the cable commands and
  the 9 tensions, every ``RECORD_PERIOD`` s;
- ``planner/mode``: the control mode of each decision (a text log);
  ``planner/solve_ms``: the solve time of each planned decision;
- ``planner/candidates``: at each solve, the 32 best-weighted candidates' predicted CoM paths
  (``control.mppi_controller.TRACE_PLANS``),
  coloured by importance weight (yellow: high, blue: low); ``planner/best``: the best one,
  drawn thicker in green.

The file is written beside its final name and moved there when the episode ends, so that
an interrupted run leaves no half-written recording.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.courses import Course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.interfaces import Decision
from tensegrity_mpc.io import temporary_path_beside
from tensegrity_mpc.robot import (
    ACTUATED_CABLE_END_CAPS,
    NUM_ACTUATED_CABLES,
    PASSIVE_TENDON_END_CAPS,
    RobotParameters,
)

RECORD_PERIOD = 0.05  # s between recorded robot poses, commands and tensions
TIMELINE = "sim_time"
BOX_COLOURS = {
    "wall": (140, 110, 90, 255),
    "ceiling": (120, 90, 160, 160),
    "ramp": (150, 150, 150, 255),
    "floor": (150, 150, 150, 255),
}
ROD_COLOUR = (40, 40, 40, 255)
SLACK_COLOUR = (90, 140, 220, 255)
TAUT_COLOUR = (220, 60, 40, 255)
TENDON_COLOUR = (120, 120, 120, 255)
BEST_COLOUR = (40, 200, 60, 255)
PATH_POINTS = 400  # most points of the CoM path logged at a decision
TRACE_LIFT = 0.15  # m above the CoM, as in the videos: the body would hide the paths


def _rerun():
    try:
        import rerun
    except ImportError:
        raise UserError(
            '--rerun needs the rerun extra: pip install -e ".[rerun]" (rerun-sdk)'
        ) from None
    return rerun


class EpisodeRecording:
    """Records one episode on ``course`` into ``path`` (an ``.rrd`` file)."""

    def __init__(self, path: Path, course: Course, cost_map: CostMap, control_period: float):
        path = Path(path)
        if path.suffix != ".rrd":
            raise UserError(f"--rerun: {path} must end in .rrd")
        if path.is_dir():
            raise UserError(f"--rerun: {path} is a folder")
        if not path.parent.is_dir():
            raise UserError(f"--rerun: folder {path.parent} does not exist")
        self.rr = _rerun()
        self.path = path
        self.temporary = temporary_path_beside(path)
        self.stream = self.rr.RecordingStream("tensegrity_mpc")
        self.stream.save(str(self.temporary))
        self.every = max(1, round(RECORD_PERIOD / control_period))
        self.steps = 0
        self.path_points: list[np.ndarray] = []
        self.plot_times: list[float] = []
        self.commands: list[np.ndarray] = []
        self.tensions: list[np.ndarray] = []
        self.end_cap_radius = RobotParameters().end_cap_radius
        self._log_course(course, cost_map)

    def _log_course(self, course: Course, cost_map: CostMap) -> None:
        from scipy.spatial.transform import Rotation

        rr, stream = self.rr, self.stream
        boxes = list(course.boxes)
        if boxes:
            quaternions = [Rotation.from_matrix(box.rotation()).as_quat() for box in boxes]
            stream.log(
                "course/boxes",
                rr.Boxes3D(
                    centers=[box.center for box in boxes],
                    half_sizes=[box.half_size for box in boxes],
                    quaternions=[rr.Quaternion(xyzw=q) for q in quaternions],
                    colors=[BOX_COLOURS.get(box.kind, (150, 150, 150, 255)) for box in boxes],
                    labels=[box.name for box in boxes],
                    fill_mode="solid",
                ),
                static=True,
            )
        goal = course.goal
        circle = np.linspace(0.0, 2 * np.pi, 65)
        ring = np.stack(
            [
                goal.x + goal.radius * np.cos(circle),
                goal.y + goal.radius * np.sin(circle),
                np.full_like(circle, 0.005),
            ],
            axis=1,
        )
        stream.log("course/goal", rr.LineStrips3D([ring], colors=[(60, 180, 60, 255)]), static=True)
        stream.log("cost_map", rr.Image(cost_map_image(cost_map)), static=True)

    def step(
        self, time: float, end_caps: np.ndarray, command: np.ndarray, tensions: np.ndarray
    ) -> None:
        """After a control period: the robot (every ``RECORD_PERIOD`` s), its commands and
        cable tensions ``[9]`` (N)."""
        self.steps += 1
        self.path_points.append(geometry.robot_center_of_mass(end_caps))
        if self.steps % self.every:
            return
        rr, stream = self.rr, self.stream
        stream.set_time(TIMELINE, duration=time)
        rods = [end_caps[2 * i : 2 * i + 2] for i in range(3)]
        stream.log("robot/rods", rr.LineStrips3D(rods, radii=0.008, colors=[ROD_COLOUR]))
        pairs = ACTUATED_CABLE_END_CAPS + PASSIVE_TENDON_END_CAPS
        cables = [end_caps[[a, b]] for a, b in pairs]
        colours = [
            (TAUT_COLOUR if tensions[k] > 0 else SLACK_COLOUR)
            if k < NUM_ACTUATED_CABLES
            else TENDON_COLOUR
            for k in range(len(pairs))
        ]
        stream.log("robot/cables", rr.LineStrips3D(cables, radii=0.002, colors=colours))
        stream.log("robot/end_caps", rr.Points3D(end_caps, radii=self.end_cap_radius))
        # Plots go out as columns at the end: one row per scalar costs far more.
        self.plot_times.append(time)
        self.commands.append(np.asarray(command, dtype=float))
        self.tensions.append(np.asarray(tensions, dtype=float))

    def decision(self, time: float, decision: Decision) -> None:
        """A controller's decision: its mode, solve time and predicted candidates."""
        rr, stream = self.rr, self.stream
        stream.set_time(TIMELINE, duration=time)
        stream.log("planner/mode", rr.TextLog(decision.mode))
        if self.path_points:
            # At most PATH_POINTS points: a long episode's file stays small.
            points = np.array(self.path_points[:: max(1, len(self.path_points) // PATH_POINTS)])
            points = np.vstack([points, self.path_points[-1]])
            stream.log("robot/com_path", rr.LineStrips3D([points], colors=[(200, 40, 40, 255)]))
        if decision.solve_time is not None:
            stream.log("planner/solve_ms", rr.Scalars(1000.0 * decision.solve_time))
        if decision.plans is None:
            stream.log("planner/candidates", rr.Clear(recursive=False))
            stream.log("planner/best", rr.Clear(recursive=False))
            return
        plans = np.asarray(decision.plans) + np.array([0.0, 0.0, TRACE_LIFT])
        weights = decision.plan_weights
        if weights is None:
            weights = np.linspace(1.0, 0.0, len(plans))
        stream.log(
            "planner/candidates",
            rr.LineStrips3D(list(plans), radii=0.003, colors=weight_colours(weights)),
        )
        stream.log("planner/best", rr.LineStrips3D([plans[0]], radii=0.006, colors=[BEST_COLOUR]))

    def _send_plots(self) -> None:
        rr = self.rr
        times = [rr.TimeColumn(TIMELINE, duration=np.array(self.plot_times))]
        for name, rows in (("commands", self.commands), ("tensions", self.tensions)):
            table = np.array(rows)
            for k in range(table.shape[1]):
                self.stream.send_columns(
                    f"plots/{name}/cable_{k}",
                    indexes=times,
                    columns=rr.Scalars.columns(scalars=table[:, k]),
                )

    def close(self, keep: bool = True) -> None:
        """Finish the file; move it to its name (``keep``) or remove it."""
        if keep and self.plot_times:
            self._send_plots()
        self.stream.flush()
        self.stream.disconnect()
        if keep:
            os.replace(self.temporary, self.path)
        elif self.temporary.exists():
            self.temporary.unlink()


def weight_colours(weights: np.ndarray) -> np.ndarray:
    """RGBA ``[k, 4]`` (uint8) from importance weights ``[k]``: yellow for the largest,
    blue for the smallest (relative to the largest)."""
    from matplotlib import colormaps

    weights = np.asarray(weights, dtype=float)
    top = weights.max() if weights.size and weights.max() > 0 else 1.0
    return (colormaps["plasma"](np.clip(weights / top, 0.0, 1.0)) * 255).astype(np.uint8)


def cost_map_image(cost_map: CostMap) -> np.ndarray:
    """The cost-to-go as an RGB image ``[ny, nx, 3]`` (uint8), +y up, blocked cells grey."""
    from matplotlib import colormaps

    values = cost_map.values
    finite = np.isfinite(values)
    top = values[finite].max() if finite.any() else 1.0
    image = colormaps["viridis"](np.where(finite, values / max(top, 1e-9), 0.0))[..., :3]
    image[~finite] = 0.5
    return (255 * image[::-1]).astype(np.uint8)
