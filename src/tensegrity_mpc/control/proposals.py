"""Candidate plans for the navigation MPPI from the motion primitives.

Gaussian noise around a warm start rarely makes the coordinated, seconds-long cable
pattern a turn needs (a 30 degree turn is three cables reeled in together, held, then a
second pattern). ``PrimitiveProposals`` hands the MPPI the primitives' own patterns as
open-loop plans (``primitives.plans``) from the robot's present face and cable lengths:
every primitive from its first phase, and from each later phase (the rest of a pattern
under way: without these, a turn begun at one solve could only be restarted, not
continued, at the next). The model scores them like any other sample and the weighted
update mixes them in; nothing switches modes, so every command is MPPI's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from tensegrity_mpc.interfaces import Observation
from tensegrity_mpc.primitives import NAMES, GaitLibrary, load_gait_library
from tensegrity_mpc.primitives.gaits import ON_REVERSED_FACE
from tensegrity_mpc.primitives.plans import open_loop_plan
from tensegrity_mpc.primitives.runner import gait_phases
from tensegrity_mpc.robot import RobotParameters

if TYPE_CHECKING:
    from tensegrity_mpc.control.settings import MPPISettings


class PrimitiveProposals:
    """``proposals(observation) -> [P, T, 6]`` (motor commands in [-1, 1]): each primitive
    in ``names`` as an open-loop plan over ``knots`` knots of ``knot_duration`` s, with
    ``knot_steps`` control periods per knot, from each of its phases but the return to
    rest (``P = 8`` with the bundled gaits)."""

    def __init__(
        self,
        knots: int,
        knot_steps: int,
        knot_duration: float,
        names: tuple[str, ...] = NAMES,
        library: GaitLibrary | None = None,
        params: RobotParameters | None = None,
    ) -> None:
        self.knots, self.knot_steps, self.knot_duration = knots, knot_steps, knot_duration
        self.names = names
        self.library = library or load_gait_library()
        self.params = params or RobotParameters()
        self._faces = self.params.side_faces()
        # At most this many plans per call (a roll's gait swaps with its reverse on some
        # faces, which a user's gait file may give another phase count).
        self.count = sum(
            max(
                len(self.library.gait(gait).phases)
                for gait in (name, ON_REVERSED_FACE.get(name, name))
            )
            for name in names
        )

    def plans(self, observation: Observation) -> np.ndarray:
        """The proposals as knots ``[P, K, 6]``."""
        plans = []
        # Each primitive from each phase but the last (the return to rest, which alone is
        # a plan MPPI's own samples find easily).
        for name in self.names:
            _, _, phases = gait_phases(
                name, observation.end_caps, self.library, self.params, self._faces
            )
            for start in range(len(phases) - 1):
                plans.append(
                    open_loop_plan(
                        phases,
                        observation.rest_lengths,
                        self.knots,
                        self.knot_duration,
                        self.library.tracking,
                        self.params,
                        start_phase=start,
                    )
                )
        return np.stack(plans)

    def __call__(self, observation: Observation) -> torch.Tensor:
        knots = torch.as_tensor(self.plans(observation), dtype=torch.float32)
        return knots.repeat_interleave(self.knot_steps, dim=1)


def proposals_of(settings: MPPISettings, control_period: float) -> PrimitiveProposals | None:
    """The primitive proposals of an MPPI with ``settings`` stepping at ``control_period``
    (s): over its horizon at its knots, with its gaits; ``None`` where
    ``settings.primitive_proposals`` is off."""
    if not settings.primitive_proposals:
        return None
    knot = round(settings.knot / control_period)
    return PrimitiveProposals(
        round(settings.horizon / control_period) // knot,
        knot,
        knot * control_period,
        library=load_gait_library(settings.gaits),
    )
