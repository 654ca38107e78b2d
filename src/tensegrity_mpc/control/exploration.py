"""Exploration for data collection (not in the paper): now and then, play one of MPPI's
own candidates instead of its choice.

Why: a model retrained on controller episodes only ever sees what happens after the plans
it preferred. Where it overrates a plan, the data corrects it; where it underrates one
(under the low ceiling, MuJoCo's best of 256 random plans gains 2.9 cm, the bundled GNN
thinks it gains 1.2: ``docs/results/tight_spaces/README.md``), the plan is never
executed, and nothing ever corrects it. MPPI ranks all its candidates with the model, so
the data that teaches the ranking is that of the candidates themselves, from the states
the controller visits. ``Exploration`` supplies it: at an MPPI decision, with probability
``probability``, it executes one of that solve's candidates (drawn uniformly: the
distribution ``evaluate-planning`` scores) for its whole horizon, open loop, and then
hands back to the controller with its warm start dropped.
"""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.control.base import MPPI_MODES, BaseController
from tensegrity_mpc.control.mppi_controller import MPPIController
from tensegrity_mpc.interfaces import Controller, Decision, Observation

#: The mode recorded for an explored candidate's commands.
EXPLORE_MODE = "explore"


def mppi_controller_of(controller: Controller) -> MPPIController:
    """The ``MPPIController`` inside ``controller`` (itself, a hybrid's ``mppi``, a
    wrapper's ``inner``); ``ValueError`` for a controller without one."""
    seen = 0
    while not isinstance(controller, MPPIController):
        inner = getattr(controller, "inner", None) or getattr(controller, "mppi", None)
        if inner is None or seen > 8:
            raise ValueError(f"{type(controller).__name__} has no MPPI to explore with")
        controller, seen = inner, seen + 1
    return controller


class Exploration(BaseController):
    """Wraps an MPPI-based controller: each of its MPPI decisions is, with probability
    ``probability``, replaced by a uniformly drawn candidate of that solve, ``[T, 6]``
    commands for the whole horizon, mode ``EXPLORE_MODE``. Other decisions (primitives,
    releases) pass through. ``seed`` seeds the draws (the controller's own random streams
    are untouched)."""

    def __init__(self, inner: Controller, probability: float, seed: int) -> None:
        if not 0.0 < probability <= 1.0:
            raise ValueError(f"exploration probability must be in (0, 1], got {probability}")
        self.inner, self.probability = inner, probability
        self.mppi = mppi_controller_of(inner)
        self.name = inner.name
        self.rng = np.random.default_rng(seed)
        self.explored = 0  # decisions replaced so far

    def reset(self, observation: Observation) -> None:
        self.inner.reset(observation)
        self.explored = 0

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.inner.observe(observation, command)

    def forget_plan(self) -> None:
        self.inner.forget_plan()

    def next_commands(self, observation: Observation) -> Decision:
        decision = self.inner.next_commands(observation)
        if decision.mode not in MPPI_MODES or self.rng.random() >= self.probability:
            return decision
        info = self.mppi.mppi.last
        if info is None or info.samples is None:
            return decision
        index = int(self.rng.integers(len(info.samples)))
        plan = self.mppi.mppi.knots_to_steps(info.samples[index])
        commands = plan.detach().cpu().numpy().astype(float)
        # MPPI's warm start assumed its own plan for one execute period; after a whole
        # horizon of another it describes nothing: start the next solve afresh.
        self.mppi.forget_plan()
        self.explored += 1
        return Decision(commands, EXPLORE_MODE, decision.solve_time)
