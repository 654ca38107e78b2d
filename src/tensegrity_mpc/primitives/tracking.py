"""A PID on each actuated cable's rest length, producing motor commands in [-1, 1]."""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.primitives.gaits import Tracking
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES


class CableLengthTracker:
    """Drives measured rest lengths ``[6]`` (m) towards targets ``[6]`` (m).

    The motor integrates its command (rest length rate = -u * max speed), so the
    proportional term alone converges without offset; the integral and derivative
    terms are there for noisy encoders and are zero by default. ``u > 0`` reels in, so
    a rest length above its target gives a positive command.
    """

    def __init__(self, gains: Tracking, control_period: float) -> None:
        self.gains = gains
        self.control_period = control_period
        self._integral = np.zeros(NUM_ACTUATED_CABLES)
        self._previous_error: np.ndarray | None = None

    def reset(self) -> None:
        self._integral[:] = 0.0
        self._previous_error = None

    def command(self, rest_lengths: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Motor commands ``[6]`` in [-1, 1]."""
        error = np.asarray(rest_lengths) - np.asarray(targets)
        self._integral += error * self.control_period
        derivative = (
            np.zeros(NUM_ACTUATED_CABLES)
            if self._previous_error is None
            else (error - self._previous_error) / self.control_period
        )
        self._previous_error = error
        gains = self.gains
        raw = gains.proportional * error + gains.integral * self._integral
        raw = raw + gains.derivative * derivative
        return np.clip(raw, -1.0, 1.0)

    def reached(self, rest_lengths: np.ndarray, targets: np.ndarray) -> bool:
        return bool(np.max(np.abs(np.asarray(rest_lengths) - targets)) < self.gains.tolerance)
