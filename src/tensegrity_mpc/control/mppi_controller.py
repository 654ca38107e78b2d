"""MPPI navigation over any ``BatchedDynamics``: the learned GNN, or MuJoCo as an oracle.

The controller keeps the observation history, asks the dynamics for a belief from it at
each solve, and plans with the generic ``MPPI`` under the navigation cost. It knows no
model: which dynamics it plans with is decided where controllers are built
(``tensegrity_mpc.experiments.controllers``).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from tensegrity_mpc.control.base import BaseController
from tensegrity_mpc.control.cost import NavigationCost
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.control.proposals import proposals_of
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import (
    BatchedDynamics,
    Decision,
    Observation,
    ObservationHistory,
    Prediction,
)
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES

TRACE_PLANS = 32  # candidates whose predicted paths a decision carries (videos, Rerun)


def proposal_share(weights: torch.Tensor, proposals: int) -> float:
    """The share in [0, 1] of MPPI's weights ``[M]`` on its last ``proposals`` samples.

    Summed in float64 and divided by the whole sum: float32 weights that put nearly all
    the mass on the proposals summed to 1.0000001 (seen with a fine-tuned model)."""
    weights = weights.detach().double()
    total = float(weights.sum())
    if total <= 0.0:
        return 0.0
    return min(1.0, float(weights[-proposals:].sum()) / total)


class MPPIController(BaseController):
    """MPPI over ``dynamics``; its decisions carry ``mode`` (``"mppi"`` by default)."""

    name = "mppi"

    def __init__(
        self,
        course: Course,
        dynamics: BatchedDynamics,
        settings: MPPISettings,
        seed: int = 0,
        cost_map: CostMap | None = None,
        mode: str = "mppi",
    ) -> None:
        self.course, self.dynamics, self.settings = course, dynamics, settings
        self.name = self.mode = mode
        self.cost_map = cost_map or CostMap.from_settings(course, settings)
        self.history = ObservationHistory(dynamics.command_history)
        control_period = dynamics.control_period
        steps = round(settings.horizon / control_period)
        knot = round(settings.knot / control_period)
        self.execute_steps = round(settings.execute / control_period)
        self.cost = NavigationCost(course, self.cost_map, settings)
        self.mppi = MPPI(
            dynamics=dynamics.rollout,
            cost=self.cost,
            nu=NUM_ACTUATED_CABLES,
            horizon=steps,
            num_samples=settings.samples,
            temperature=settings.temperature,
            noise_sigma=settings.noise_sigma,
            u_min=-1.0,
            u_max=1.0,
            execute_steps=self.execute_steps,
            knot_steps=knot,
            control_cost_weight=settings.control_cost_weight,
            noise_correlation=settings.noise_correlation,
            iterations=settings.solve_iterations,
            noise_anneal=settings.noise_anneal,
            seed=seed,
            # The samples are drawn where the dynamics runs (a GPU's random stream differs
            # from the CPU's: the same seed gives another episode there).
            device=getattr(dynamics, "device", "cpu"),
        )
        self.proposals = proposals_of(settings, control_period)

    def reset(self, observation: Observation) -> None:
        self.history.reset(observation)
        self.mppi.reset()

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.history.add(observation, command)

    def forget_plan(self) -> None:
        self.mppi.reset()

    def next_commands(self, observation: Observation) -> Decision:
        begin = time.perf_counter()
        # inference_mode: no autograd bookkeeping at all (measured 3 % off a GNN rollout).
        with torch.inference_mode():
            proposals = None if self.proposals is None else self.proposals(observation)
            plan = self.mppi.command(self.dynamics.belief(self.history), proposals)
        elapsed = time.perf_counter() - begin
        commands = plan[: self.execute_steps].cpu().numpy().astype(float)
        plans, weights = self.best_plans_and_weights()
        info = self.mppi.last
        proposal_weight = (
            proposal_share(info.weights, info.proposals) if info and info.proposals else None
        )
        return Decision(
            commands,
            self.mode,
            elapsed,
            plans=plans,
            costs=self.best_cost_terms(),
            plan_weights=weights,
            proposal_weight=proposal_weight,
        )

    def best_cost_terms(self) -> dict[str, float] | None:
        """The last solve's best-weighted sample's navigation cost by term (m)."""
        info = self.mppi.last
        if info is None or info.states is None:
            return None
        best = int(torch.argmax(info.weights))
        states = info.states
        one = Prediction(states.end_caps[best : best + 1], states.rest_lengths[best : best + 1])
        return {name: float(value[0]) for name, value in self.cost.terms(one).items()}

    def best_plans_and_weights(
        self, count: int = TRACE_PLANS
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The predicted CoM paths ``[k, T, 3]`` (m) of the last solve's ``count``
        best-weighted samples, best first, and their importance weights ``[k]``
        (``None, None`` before the first solve)."""
        info = self.mppi.last
        if info is None or info.states is None:
            return None, None
        best = torch.argsort(info.weights, descending=True)[:count]
        end_caps = info.states.end_caps.index_select(0, best.to(info.states.end_caps.device))
        paths = end_caps.mean(dim=-2).detach().cpu().numpy().astype(float)
        weights = info.weights.index_select(0, best.to(info.weights.device))
        return paths, weights.detach().cpu().numpy().astype(float)
