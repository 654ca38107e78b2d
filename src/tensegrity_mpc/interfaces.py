"""The contracts every part of tensegrity-mpc shares: what a robot observes, what a
dynamics model predicts, and what a controller decides.

This module imports nothing of the project and no heavy library at run time (numpy only;
torch appears in annotations alone), so the simulator, the model, the controllers and the
experiments can all depend on it without depending on each other: the simulator produces
``Observation`` without knowing who reads it, the GNN and the MuJoCo oracle implement
``BatchedDynamics`` without knowing who plans with it, and the controllers see dynamics
only through ``BatchedDynamics``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class Observation:
    """What the robot observes at one instant.

    ``end_caps`` ``[6, 3]`` (m; rows ``2i`` and ``2i+1`` are the left and right ends of
    rod ``i``); ``rest_lengths`` ``[6]`` (m, the actuated cables' encoders); ``time`` (s
    since the end of ``reset``).
    """

    time: float
    end_caps: np.ndarray
    rest_lengths: np.ndarray


@dataclass
class Prediction:
    """A batched rollout: ``end_caps`` ``[M, T, 6, 3]`` (m), ``rest_lengths`` ``[M, T, 6]`` (m)."""

    end_caps: torch.Tensor
    rest_lengths: torch.Tensor


@dataclass
class Decision:
    """A controller's choice: ``commands`` ``[n, 6]`` in [-1, 1] for the next ``n`` control
    periods, the ``mode`` that chose them (``"mppi"``, ``"cw"``, ``"release"``, ...), the
    time spent planning (s; ``None`` when nothing was planned) and, from a planner that
    predicts, ``plans``: the predicted CoM paths ``[k, T, 3]`` (m, world frame) of its
    best-weighted candidates, best first (drawn over videos), ``plan_weights`` ``[k]``
    their importance weights (of all candidates' weights, which sum to 1), ``costs``:
    the best candidate's cost by term (m; for diagnosis), and ``proposal_weight``: the
    share of the weight that fell on proposed candidates (``None`` without proposals)."""

    commands: np.ndarray
    mode: str
    solve_time: float | None = None
    plans: np.ndarray | None = None
    costs: dict[str, float] | None = None
    plan_weights: np.ndarray | None = None
    proposal_weight: float | None = None


class ObservationHistory:
    """The last two observations and the last ``command_history`` commands (oldest first):
    everything a belief may be built from."""

    def __init__(self, command_history: int) -> None:
        self.command_history = command_history
        self.observations: list[Observation] = []
        self.commands: list[np.ndarray] = []

    def reset(self, observation: Observation) -> None:
        """Start over at rest: the observation twice (zero velocity), no commands."""
        self.observations = [observation, observation]
        self.commands = []

    def add(self, observation: Observation, command: np.ndarray) -> None:
        """After one control period: the observation it ended with and its command ``[6]``."""
        self.observations = [self.observations[-1], observation]
        self.commands = ([*self.commands, np.asarray(command, dtype=float)])[
            -max(1, self.command_history) :
        ]

    def command_array(self) -> np.ndarray:
        """The kept commands ``[C, 6]`` (``C`` may be 0)."""
        width = len(self.observations[-1].rest_lengths)
        return np.array(self.commands).reshape(-1, width)


@runtime_checkable
class BatchedDynamics(Protocol):
    """A dynamics model that rolls many control sequences out at once.

    ``belief(history)`` turns what was observed into the model's starting state (the GNN:
    end caps, finite-difference velocities, encoders and past commands; the MuJoCo oracle:
    the simulator's full state, by design); ``rollout(belief, controls)`` predicts
    ``controls`` ``[M, T, 6]`` (one row per control period, in [-1, 1]) from it. An
    optional ``device`` attribute says where the controls should be made (default: CPU).
    """

    #: Past commands the belief needs (0: none).
    command_history: int
    #: Seconds per row of ``controls``.
    control_period: float

    def belief(self, history: ObservationHistory) -> Any: ...

    def rollout(self, belief: Any, controls: torch.Tensor) -> Prediction: ...


@runtime_checkable
class Controller(Protocol):
    """What the episode loop drives: ``reset`` once, then ``next_commands`` whenever the
    previous decision's commands are spent, ``observe`` after every control period."""

    name: str

    def reset(self, observation: Observation) -> None: ...

    def next_commands(self, observation: Observation) -> Decision: ...

    def observe(self, observation: Observation, command: np.ndarray) -> None: ...
