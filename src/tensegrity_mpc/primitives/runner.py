"""Running a primitive: a phase machine from observations to motor commands.

``PrimitiveRunner`` is a controller: give it the latest observation, it returns the
commands for the next control period, until ``done``. It only reads observations (end
caps and encoder rest lengths), so it drives the simulator and learned models alike.
``execute(sim, name)`` runs one primitive to completion on a ``TensegritySim``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tensegrity_mpc import geometry
from tensegrity_mpc.interfaces import Observation
from tensegrity_mpc.primitives.gaits import (
    CANONICAL_FACE,
    NAMES,
    ON_REVERSED_FACE,
    GaitLibrary,
    load_gait_library,
)
from tensegrity_mpc.primitives.symmetry import ground_face, symmetry_onto
from tensegrity_mpc.primitives.tracking import CableLengthTracker
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES, RobotParameters

SPEED_WINDOW = 0.1  # s of end-cap history over which the settling speed is measured


def se2_delta(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(dx, dy, dtheta) of ``end`` in the frame of ``start`` (both (x, y, theta)).

    dx is along the start heading, dy to its left (m); dtheta in (-pi, pi] (rad).
    """
    dx_world, dy_world = end[0] - start[0], end[1] - start[1]
    cos, sin = np.cos(start[2]), np.sin(start[2])
    return np.array(
        [
            cos * dx_world + sin * dy_world,
            -sin * dx_world + cos * dy_world,
            float(geometry.wrap_angle(end[2] - start[2])),
        ]
    )


def gait_phases(
    name: str,
    end_caps: np.ndarray,
    library: GaitLibrary,
    params: RobotParameters,
    faces: list[tuple[int, int, int]] | None = None,
) -> tuple[tuple[int, int, int], str, list[tuple[np.ndarray, float]]]:
    """Primitive ``name`` on the face the robot with ``end_caps`` ``[6, 3]`` rests on:
    the face, the canonical gait run there (roll directions swap on reversed faces), and
    its phases as (rest-length targets ``[6]`` in m, hold in s), ending with the return to
    the resting lengths (hold 0: the runner then waits until the robot is still)."""
    face = ground_face(end_caps, params.side_faces() if faces is None else faces)
    symmetry = symmetry_onto(CANONICAL_FACE, face)
    gait_used = ON_REVERSED_FACE.get(name, name) if symmetry.swaps_ends else name
    span = params.max_rest_length - params.min_rest_length
    phases = []
    for phase in library.gait(gait_used).phases:
        canonical = params.min_rest_length + np.asarray(phase.targets) * span
        actual = np.empty(NUM_ACTUATED_CABLES)
        actual[list(symmetry.cable_map)] = canonical
        phases.append((actual, phase.hold))
    phases.append((params.initial_rest_lengths(), 0.0))
    return face, gait_used, phases


class PrimitiveRunner:
    """Runs primitive ``name`` from the observation given to ``start``."""

    def __init__(
        self,
        name: str,
        library: GaitLibrary | None = None,
        params: RobotParameters | None = None,
    ) -> None:
        if name not in NAMES:
            raise ValueError(f"unknown primitive {name!r}; known: {', '.join(NAMES)}")
        self.name = name
        self.library = library or load_gait_library()
        self.params = params or RobotParameters()
        self._faces = self.params.side_faces()
        self._tracker = CableLengthTracker(self.library.tracking, self.params.control_period)
        self.done = False
        self.face: tuple[int, int, int] | None = None
        self.gait_used: str | None = None
        self._targets: list[tuple[np.ndarray, float]] = []
        self._phase = 0
        self._phase_time = 0.0
        self._held = 0.0
        self._still = 0.0
        self._history: list[np.ndarray] = []

    def start(self, observation: Observation) -> None:
        """Choose the cable roles from the face the robot rests on now."""
        self.face, self.gait_used, self._targets = gait_phases(
            self.name, observation.end_caps, self.library, self.params, self._faces
        )
        self._tracker.reset()
        self._phase = 0
        self._phase_time = self._held = self._still = 0.0
        self._history = [observation.end_caps]
        self.done = False

    def command(self, observation: Observation) -> np.ndarray:
        """Motor commands ``[6]`` for the next control period; zeros once ``done``."""
        if self.face is None:
            self.start(observation)
        dt = self.params.control_period
        self._history.append(observation.end_caps)
        window = max(1, round(SPEED_WINDOW / dt))
        self._history = self._history[-(window + 1) :]
        if self.done:
            return np.zeros(NUM_ACTUATED_CABLES)
        targets, hold = self._targets[self._phase]
        last_phase = self._phase == len(self._targets) - 1
        tracking = self.library.tracking
        if self._tracker.reached(observation.rest_lengths, targets):
            self._held += dt
        self._phase_time += dt
        if last_phase:
            speed = self._end_cap_speed()
            self._still = self._still + dt if speed < tracking.settle_speed else 0.0
            settled = self._held > 0 and self._still >= tracking.settle_time
            if settled or self._phase_time >= tracking.settle_timeout:
                self.done = True
                return np.zeros(NUM_ACTUATED_CABLES)
        elif self._held >= hold or self._phase_time >= tracking.phase_timeout:
            self._phase += 1
            self._phase_time = self._held = 0.0
            self._tracker.reset()
            targets = self._targets[self._phase][0]
        return self._tracker.command(observation.rest_lengths, targets)

    def _end_cap_speed(self) -> float:
        if len(self._history) < 2:
            return np.inf
        span = (len(self._history) - 1) * self.params.control_period
        moved = np.linalg.norm(self._history[-1] - self._history[0], axis=1)
        return float(moved.max() / span)


@dataclass
class PrimitiveResult:
    """What one primitive did. Poses are (x, y, heading) (m, m, rad)."""

    name: str
    gait_used: str  # the canonical gait run (roll directions swap on reversed faces)
    face_before: tuple[int, int, int]
    face_after: tuple[int, int, int]
    start_pose: np.ndarray
    end_pose: np.ndarray
    delta: np.ndarray  # (dx along the start heading, dy to its left, dtheta)
    duration: float  # s
    commands: np.ndarray = field(repr=False)  # [steps, 6]

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "gait_used": self.gait_used,
            "face_before": list(self.face_before),
            "face_after": list(self.face_after),
            "start_pose": self.start_pose.tolist(),
            "end_pose": self.end_pose.tolist(),
            "delta": self.delta.tolist(),
            "duration": self.duration,
        }


class StepDynamics:
    """What ``execute`` needs of a dynamics: the latest observation, and a step.

    ``TensegritySim`` is one; a learned model wrapped to step one control period is
    another.
    """

    params: RobotParameters

    def observation(self) -> Observation: ...

    def step(self, u: np.ndarray) -> Observation: ...


def execute(
    sim: StepDynamics,
    name: str,
    library: GaitLibrary | None = None,
    max_duration: float = 30.0,
    on_step=None,
) -> PrimitiveResult:
    """Run primitive ``name`` to completion on ``sim`` and return what it did.

    ``on_step(observation, command)``, if given, is called after every control period
    (to record or render). Stops after ``max_duration`` s even if not finished.
    """
    runner = PrimitiveRunner(name, library=library, params=sim.params)
    observation = sim.observation()
    runner.start(observation)
    start_pose = geometry.se2_pose(observation.end_caps)
    commands = []
    steps = round(max_duration / sim.params.control_period)
    for _ in range(steps):
        command = runner.command(observation)
        if runner.done:
            break
        observation = sim.step(command)
        commands.append(command)
        if on_step is not None:
            on_step(observation, command)
    end_pose = geometry.se2_pose(observation.end_caps)
    return PrimitiveResult(
        name=name,
        gait_used=runner.gait_used or name,
        face_before=runner.face or (0, 0, 0),
        face_after=ground_face(observation.end_caps, runner._faces),
        start_pose=start_pose,
        end_pose=end_pose,
        delta=se2_delta(start_pose, end_pose),
        duration=len(commands) * sim.params.control_period,
        commands=np.array(commands).reshape(-1, NUM_ACTUATED_CABLES),
    )
