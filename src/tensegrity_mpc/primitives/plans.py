"""Primitives as open-loop plans: a gait's cable pattern as piecewise-constant commands.

A primitive normally runs closed loop (``PrimitiveRunner``: a PID on each cable's rest
length, phase by phase). A planner that scores whole command sequences with a dynamics
model (MPPI) needs the same pattern as a sequence it can roll out: ``open_loop_plan``
plays a gait's phases (``runner.gait_phases``) against the motor model alone (a rest
length moves by ``-u x max_cable_speed`` per second, within the winch limits), one knot
of ``knot_duration`` s at a time, each knot's command the one that brings every cable as
close to its target as the knot allows. The pattern is the runner's; the timing is the
knot grid's. Measured in MuJoCo from rest on flat ground with 0.5 s knots
(``benchmarks/open_loop_primitives.py``): cw turns 25.8 degrees, ccw 28.5, roll_forward
rolls 0.264 m, in 5-6.5 s (the closed-loop primitives: 26.8, 30.2 degrees, 0.260 m, in
4.5-6.3 s).
"""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.primitives.gaits import Tracking
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES, RobotParameters


def open_loop_plan(
    phases: list[tuple[np.ndarray, float]],
    rest_lengths: np.ndarray,
    knots: int,
    knot_duration: float,
    tracking: Tracking,
    params: RobotParameters,
    start_phase: int = 0,
    hold_scale: float = 1.0,
) -> np.ndarray:
    """Knot commands ``[knots, 6]`` in [-1, 1] that play ``phases`` (rest-length targets
    ``[6]`` in m and holds in s, as ``gait_phases`` gives them) from cables at
    ``rest_lengths`` ``[6]`` (m), from phase ``start_phase`` on, each hold scaled by
    ``hold_scale``; zeros once the last phase's targets are reached.

    A phase ends when its targets have been held for its hold (every cable within the
    tracking tolerance) or after ``tracking.phase_timeout`` s, as in the runner. From
    cables at phase ``p - 1``'s targets, ``start_phase = p`` is the rest of a pattern
    under way.
    """
    if knots < 1 or knot_duration <= 0 or hold_scale < 0:
        raise ValueError("need knots >= 1, knot_duration > 0 and hold_scale >= 0")
    if not 0 <= start_phase < len(phases):
        raise ValueError(f"start_phase must be in [0, {len(phases) - 1}], got {start_phase}")
    reach = params.max_cable_speed * knot_duration  # m a cable moves in a knot at |u| = 1
    lengths = np.asarray(rest_lengths, dtype=float).copy()
    plan = np.zeros((knots, NUM_ACTUATED_CABLES))
    phase, held, phase_time = start_phase, 0.0, 0.0
    for knot in range(knots):
        if phase == len(phases):
            break  # the pattern is over: the remaining knots hold still
        targets, hold = phases[phase]
        error = lengths - targets
        command = np.clip(error / reach, -1.0, 1.0)
        plan[knot] = command
        lengths = np.clip(lengths - command * reach, params.min_rest_length, params.max_rest_length)
        # The share of this knot spent at the targets (none while a cable is on its way).
        travel = float(np.max(np.abs(error))) / reach
        if np.max(np.abs(lengths - targets)) < tracking.tolerance and travel <= 1.0:
            held += (1.0 - travel) * knot_duration
        phase_time += knot_duration
        if (held > 0.0 and held >= hold * hold_scale) or phase_time >= tracking.phase_timeout:
            phase, held, phase_time = phase + 1, 0.0, 0.0
    return plan
