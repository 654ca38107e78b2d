"""Model predictive path integral control, generic: any batched dynamics and cost.

``MPPI`` knows nothing of tensegrities. Shapes: ``nu`` controls; a plan of ``horizon``
steps held on ``knots = horizon / knot_steps`` knots (piecewise constant); ``M =
num_samples`` samples per solve.

Each ``command(state)``:

1. samples Gaussian noise ``[M, K, nu]`` (std ``noise_sigma``) around the warm-started
   nominal knots, correlated from knot to knot by ``noise_correlation`` ``rho`` (a
   stationary AR(1): ``e_k = rho e_(k-1) + sqrt(1 - rho^2) n_k``, each knot's std still
   ``noise_sigma``; 0 is white noise); sample 0 is the nominal itself (noise-free);
   **proposals** ``[P, T, nu]`` (given to ``command``, or returned by the ``proposals``
   callable from the state) take the places of the last ``P`` samples, as they are (no
   noise; each knot the mean of its steps): candidates from any distribution a user
   knows, e.g. a robot's hand-made gaits, which the weighted update then mixes like
   any other sample;
2. clamps the noisy knots to ``[u_min, u_max]`` and recomputes the noise from the
   clamped values;
3. rolls every sample out: ``dynamics(state, controls [M, T, nu]) -> states [M, T, ...]``;
4. costs ``cost(states, controls) -> [M]`` plus the control cost
   ``temperature * control_cost_weight * sum_k nominal_k^T Sigma^-1 noise_k``; a sample
   whose cost is NaN or inf gets infinite cost and zero weight;
5. weights ``w = exp(-(S - min S) / temperature)`` normalised (the paper's importance
   weights with the minimum as baseline; ``temperature`` is the paper's beta), and moves
   the nominal by the weighted noise;
6. with ``iterations`` > 1, repeats steps 1-5 around the moved nominal, each further
   round's noise std the previous one's times ``noise_anneal`` (annealed refinement:
   the first round explores, the later ones polish; the proposals join every round);
7. returns the plan ``[T, nu]``; the next call starts from it shifted by ``execute_steps``
   (the tail repeats the last knot).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

Dynamics = Callable[[object, torch.Tensor], torch.Tensor]
Cost = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
#: From the state ``command`` is given, candidate control sequences ``[P, T, nu]`` (or
#: ``None`` for none this time).
Proposals = Callable[[object], torch.Tensor | None]


@dataclass
class SolveInfo:
    """What the last solve did (times in s)."""

    costs: torch.Tensor  # [M]
    weights: torch.Tensor  # [M]
    best_cost: float
    nominal_cost: float
    diverged: int  # samples with NaN or inf cost
    timings: dict[str, float] = field(default_factory=dict)
    states: object = None  # the dynamics' output for the M samples (as ``dynamics`` returns)
    proposals: int = 0  # how many of the samples (the last ones) were proposals
    round_best_costs: list[float] = field(default_factory=list)  # each round's best cost
    samples: torch.Tensor | None = None  # [M, K, nu] the last round's clamped knots


def _as_vector(value: float | torch.Tensor, nu: int, device, dtype) -> torch.Tensor:
    tensor = torch.as_tensor(value, dtype=dtype, device=device)
    if tensor.ndim == 0:
        tensor = tensor.expand(nu)
    if tensor.shape != (nu,):
        raise ValueError(f"expected a float or a [{nu}] tensor, got shape {tuple(tensor.shape)}")
    return tensor.clone()


class MPPI:
    """Generic MPPI over batched dynamics (see the module docstring)."""

    def __init__(
        self,
        dynamics: Dynamics,
        cost: Cost,
        nu: int,
        horizon: int,
        num_samples: int,
        temperature: float,
        noise_sigma: float | torch.Tensor,
        u_min: float | torch.Tensor,
        u_max: float | torch.Tensor,
        execute_steps: int = 1,
        knot_steps: int = 1,
        control_cost_weight: float = 1.0,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        initial_plan: torch.Tensor | None = None,
        noise_correlation: float = 0.0,
        proposals: Proposals | None = None,
        iterations: int = 1,
        noise_anneal: float = 1.0,
    ) -> None:
        if horizon < 1 or num_samples < 1 or nu < 1:
            raise ValueError("horizon, num_samples and nu must be >= 1")
        if horizon % knot_steps != 0:
            raise ValueError("horizon must be a whole number of knots (knot_steps)")
        if execute_steps % knot_steps != 0:
            raise ValueError("execute_steps must be a whole number of knots")
        if temperature <= 0:
            raise ValueError("temperature must be > 0")
        if not 0.0 <= noise_correlation < 1.0:
            raise ValueError("noise_correlation must be in [0, 1)")
        if iterations < 1:
            raise ValueError("iterations must be >= 1")
        if not 0.0 < noise_anneal <= 1.0:
            raise ValueError("noise_anneal must be in (0, 1]")
        self.iterations, self.noise_anneal = iterations, noise_anneal
        self.dynamics, self.cost, self.proposals = dynamics, cost, proposals
        self.nu, self.horizon, self.num_samples = nu, horizon, num_samples
        self.temperature, self.control_cost_weight = temperature, control_cost_weight
        self.execute_steps, self.knot_steps = execute_steps, knot_steps
        self.knots = horizon // knot_steps
        self.device, self.dtype = torch.device(device), dtype
        self.noise_sigma = _as_vector(noise_sigma, nu, self.device, dtype)
        self.noise_correlation = noise_correlation
        self._correlate = self._correlation_matrix(noise_correlation) if noise_correlation else None
        if torch.any(self.noise_sigma <= 0):
            raise ValueError("noise_sigma must be > 0")
        self.u_min = _as_vector(u_min, nu, self.device, dtype)
        self.u_max = _as_vector(u_max, nu, self.device, dtype)
        if torch.any(self.u_min > self.u_max):
            raise ValueError("u_min must be <= u_max")
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.nominal = torch.zeros(self.knots, nu, device=self.device, dtype=dtype)
        if initial_plan is not None:
            self.nominal = self._to_knots(
                torch.as_tensor(initial_plan, device=self.device, dtype=dtype)
            )
        self.nominal = self._clamp(self.nominal)
        self.last: SolveInfo | None = None

    def _correlation_matrix(self, rho: float) -> torch.Tensor:
        """``[K, K]`` lower-triangular ``L`` with ``e = L n`` the AR(1) of white ``n``."""
        k = torch.arange(self.knots, device=self.device, dtype=self.dtype)
        lag = k[:, None] - k[None, :]
        scale = torch.full((self.knots,), (1.0 - rho * rho) ** 0.5, dtype=self.dtype)
        scale[0] = 1.0  # the first knot is the stationary distribution itself
        powers = torch.where(lag >= 0, rho ** lag.clamp(min=0), torch.zeros_like(lag))
        return powers * scale.to(self.device)[None, :]

    def _clamp(self, controls: torch.Tensor) -> torch.Tensor:
        return torch.maximum(torch.minimum(controls, self.u_max), self.u_min)

    def _to_knots(self, plan: torch.Tensor) -> torch.Tensor:
        if plan.shape != (self.horizon, self.nu):
            raise ValueError(f"a plan is [{self.horizon}, {self.nu}], got {tuple(plan.shape)}")
        return plan[:: self.knot_steps].clone()

    def knots_to_steps(self, knots: torch.Tensor) -> torch.Tensor:
        """``[..., K, nu]`` -> ``[..., T, nu]`` (piecewise constant)."""
        return knots.repeat_interleave(self.knot_steps, dim=-2)

    def reset(self, plan: torch.Tensor | None = None) -> None:
        """Forget the warm start (zeros, or ``plan`` ``[T, nu]``)."""
        self.nominal = (
            torch.zeros_like(self.nominal) if plan is None else self._clamp(self._to_knots(plan))
        )

    def candidates(self, proposals: torch.Tensor | None = None) -> torch.Tensor:
        """Candidate sequences ``[M, T, nu]`` drawn as ``command``'s first round draws them
        (steps 1-2), around the current nominal; sample 0 is the nominal, the last ``P``
        are ``proposals`` ``[P, T, nu]`` if given. Advances the random stream."""
        samples, _ = self._sample_knots(proposals)
        return self.knots_to_steps(samples)

    def _proposal_knots(self, proposals: torch.Tensor) -> torch.Tensor:
        """Proposals ``[P, T, nu]`` as knots ``[P, K, nu]`` (each knot its steps' mean)."""
        proposals = torch.as_tensor(proposals, device=self.device, dtype=self.dtype)
        count = proposals.shape[0] if proposals.ndim == 3 else 0
        if proposals.shape != (count, self.horizon, self.nu):
            raise ValueError(
                f"proposals are [P, {self.horizon}, {self.nu}], got {tuple(proposals.shape)}"
            )
        if count >= self.num_samples:
            raise ValueError(
                f"{count} proposals leave no room for the nominal among {self.num_samples} samples"
            )
        if not torch.isfinite(proposals).all():
            raise ValueError("proposals must be finite")
        return proposals.reshape(count, self.knots, self.knot_steps, self.nu).mean(dim=2)

    def _sample_knots(
        self, proposals: torch.Tensor | None = None, noise_scale: float = 1.0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Clamped knots ``[M, K, nu]`` (the nominal, noisy copies with std ``noise_scale *
        noise_sigma``, then ``proposals``) and their offsets from the nominal."""
        noise = torch.randn(
            self.num_samples,
            self.knots,
            self.nu,
            generator=self.generator,
            device=self.device,
            dtype=self.dtype,
        ) * (self.noise_sigma * noise_scale)  # x 1.0 is exact: one round stays bit-equal
        if self._correlate is not None:
            noise = torch.einsum("kj,mjn->mkn", self._correlate, noise)
        noise[0] = 0.0  # keep the nominal among the candidates
        samples = self.nominal.unsqueeze(0) + noise
        if proposals is not None:
            knots = self._proposal_knots(proposals)
            if len(knots):
                samples[self.num_samples - len(knots) :] = knots
        samples = self._clamp(samples)
        return samples, samples - self.nominal.unsqueeze(0)

    def _round(
        self,
        state: object,
        proposals: torch.Tensor | None,
        noise_scale: float,
        timings: dict[str, float],
    ) -> SolveInfo:
        """One round of steps 1-5 around the current nominal (moved in place); adds its
        phases' times (s) to ``timings``."""
        begin = time.perf_counter()
        samples, noise = self._sample_knots(proposals, noise_scale)
        proposed = 0 if proposals is None else len(proposals)
        controls = self.knots_to_steps(samples)
        timings["sample"] += time.perf_counter() - begin
        begin = time.perf_counter()
        states = self.dynamics(state, controls)
        timings["rollout"] += time.perf_counter() - begin
        begin = time.perf_counter()
        costs = torch.as_tensor(self.cost(states, controls), device=self.device).to(self.dtype)
        sigma = self.noise_sigma * noise_scale
        inverse_variance = 1.0 / (sigma * sigma)
        control_cost = (self.nominal.unsqueeze(0) * inverse_variance * noise).sum(dim=(1, 2))
        costs = costs + self.temperature * self.control_cost_weight * control_cost
        finite = torch.isfinite(costs)
        costs = torch.where(finite, costs, torch.full_like(costs, float("inf")))
        if finite.any():
            baseline = costs[finite].min()
            weights = torch.where(
                finite, torch.exp(-(costs - baseline) / self.temperature), torch.zeros_like(costs)
            )
            weights = weights / weights.sum()
            self.nominal = self._clamp(self.nominal + (weights[:, None, None] * noise).sum(0))
        else:
            weights = torch.zeros_like(costs)
        timings["update"] += time.perf_counter() - begin
        return SolveInfo(
            costs=costs,
            weights=weights,
            best_cost=float(costs.min()),
            nominal_cost=float(costs[0]),
            diverged=int((~finite).sum()),
            timings=timings,
            states=states,
            proposals=proposed,
            samples=samples,
        )

    def command(self, state: object, proposals: torch.Tensor | None = None) -> torch.Tensor:
        """The optimised plan ``[T, nu]`` from ``state``; warm-starts the next call.

        ``proposals`` ``[P, T, nu]`` (``P < M``), else those of the ``proposals`` callable
        given at construction, join the candidates (see the module docstring)."""
        timings = {"sample": 0.0, "rollout": 0.0, "update": 0.0}
        begin = time.perf_counter()
        if proposals is None and self.proposals is not None:
            proposals = self.proposals(state)
        timings["sample"] += time.perf_counter() - begin
        round_best_costs: list[float] = []
        for round_index in range(self.iterations):
            info = self._round(state, proposals, self.noise_anneal**round_index, timings)
            round_best_costs.append(info.best_cost)
        info.round_best_costs = round_best_costs
        self.last = info
        plan = self.knots_to_steps(self.nominal)
        shift = self.execute_steps // self.knot_steps
        if shift:
            tail = self.nominal[-1:].expand(min(shift, self.knots), self.nu)
            self.nominal = torch.cat([self.nominal[shift:], tail], dim=0)[: self.knots]
        return plan
