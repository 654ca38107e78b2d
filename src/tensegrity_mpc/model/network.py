"""The learnable core: encode-process-decode over the dense, fixed-shape robot graph.

Kept apart from the physics pre- and post-processing (``graph``, ``dynamics``): this
module sees normalised feature tensors and returns normalised predictions.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

from tensegrity_mpc.model.graph import (
    BODY_RECEIVERS,
    BODY_SENDERS,
    CABLE_RECEIVERS,
    CABLE_SENDERS,
    END_CAP_NODES,
    NUM_ACTUATED,
    NUM_CABLES,
    NUM_ROBOT_NODES,
    SELF_RECEIVERS,
    SELF_SENDERS,
)


def apply_mlp(module: nn.Sequential, values: torch.Tensor) -> torch.Tensor:
    """``module(values)`` for an ``mlp``, by direct functional calls: the same kernels and
    values without the per-module call machinery (the fast path calls 22 MLPs per step)."""
    first, _, second, *norm = module
    hidden = torch.relu(functional.linear(values, first.weight, first.bias))
    out = functional.linear(hidden, second.weight, second.bias)
    if norm:
        layer = norm[0]
        out = functional.layer_norm(
            out, layer.normalized_shape, layer.weight, layer.bias, layer.eps
        )
    return out


def mlp(inputs: int, width: int, outputs: int, layer_norm: bool = True) -> nn.Sequential:
    """Two linear layers with a ReLU between, then LayerNorm (not on decoders)."""
    layers: list[nn.Module] = [nn.Linear(inputs, width), nn.ReLU(), nn.Linear(width, outputs)]
    if layer_norm:
        layers.append(nn.LayerNorm(outputs))
    return nn.Sequential(*layers)


class Normalizer(nn.Module):
    """Per-feature running mean and standard deviation, saved with the model (buffers).

    ``accumulate`` adds a batch to the statistics (masked rows ignored); the statistics are
    then used as they stand (training freezes them after a number of batches).
    """

    def __init__(self, size: int, std_floor: float = 1e-3) -> None:
        super().__init__()
        self.std_floor = std_floor
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("total", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("total_squares", torch.zeros(size, dtype=torch.float64))
        self._cache: tuple | None = None  # (key, mean, std) in the last dtype asked for

    @torch.no_grad()
    def accumulate(self, values: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        flat = values.reshape(-1, values.shape[-1]).to(torch.float64)
        if mask is not None:
            flat = flat[mask.reshape(-1)]
        self.count += flat.shape[0]
        self.total += flat.sum(0)
        self.total_squares += (flat * flat).sum(0)

    def mean_std(self) -> tuple[torch.Tensor, torch.Tensor]:
        count = self.count.clamp_min(1.0)
        mean = self.total / count
        variance = (self.total_squares / count - mean * mean).clamp_min(0.0)
        std = torch.sqrt(variance).clamp_min(self.std_floor)
        return mean, std

    def _statistics(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # Cached until the buffers change (in-place updates bump their versions), so that
        # rollouts do not recompute the statistics at every call.
        key = (
            self.count._version,
            self.total._version,
            self.total_squares._version,
            self.count.data_ptr(),
            like.dtype,
            like.device,
        )
        if self._cache is None or self._cache[0] != key:
            mean, std = self.mean_std()
            self._cache = (key, mean.to(like.dtype), std.to(like.dtype))
        return self._cache[1], self._cache[2]

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        mean, std = self._statistics(values)
        return (values - mean) / std

    def inverse(self, values: torch.Tensor) -> torch.Tensor:
        mean, std = self._statistics(values)
        return values * std + mean


class EncodeProcessDecode(nn.Module):
    """Encoders per node and edge type, ``steps`` unshared message-passing steps with
    residual node and edge updates and sum aggregation, and two decoders:

    - ``h`` velocity changes ``[B, h, 6, 3]`` (normalised) from the end-cap node latents;
    - ``h`` rest-length changes ``[B, h, 6]`` (normalised) from the actuated cables' edge
      latents (both directions).
    """

    EDGE_TYPES = ("body", "cable", "contact", "self")

    def __init__(self, sizes: dict[str, int], latent: int, steps: int, horizon: int) -> None:
        super().__init__()
        self.latent, self.steps, self.horizon = latent, steps, horizon
        self.robot_encoder = mlp(sizes["robot_nodes"], latent, latent)
        self.environment_encoder = mlp(sizes["environment_nodes"], latent, latent)
        self.edge_encoders = nn.ModuleDict(
            {
                "body": mlp(sizes["body_edges"], latent, latent),
                "cable": mlp(sizes["cable_edges"], latent, latent),
                "contact": mlp(sizes["contact_edges"], latent, latent),
                "self": mlp(sizes["contact_edges"], latent, latent),
            }
        )
        self.edge_updates = nn.ModuleList(
            nn.ModuleDict({kind: mlp(3 * latent, latent, latent) for kind in self.EDGE_TYPES})
            for _ in range(steps)
        )
        self.node_updates = nn.ModuleList(
            mlp((1 + len(self.EDGE_TYPES)) * latent, latent, latent) for _ in range(steps)
        )
        self.velocity_decoder = mlp(latent, latent, 3 * horizon, layer_norm=False)
        self.rest_decoder = mlp(2 * latent, latent, horizon, layer_norm=False)
        for kind, senders, receivers in (
            ("body", BODY_SENDERS, BODY_RECEIVERS),
            ("cable", CABLE_SENDERS, CABLE_RECEIVERS),
            ("self", SELF_SENDERS, SELF_RECEIVERS),
        ):
            self.register_buffer(f"{kind}_senders", torch.tensor(senders), persistent=False)
            self.register_buffer(f"{kind}_receivers", torch.tensor(receivers), persistent=False)
        self.register_buffer("end_cap_nodes", torch.tensor(END_CAP_NODES), persistent=False)

    def make_identity_steps(self, first: int) -> None:
        """Message-passing steps ``first`` and later pass their latents on unchanged: the
        final LayerNorm of each of their edge and node updates gets zero gain and bias, so
        every residual update is exactly zero (``model.train``'s ``deepen_initial``: a
        deeper model that starts by predicting what a shallower one did, and still learns,
        since the gains' gradients are not zero)."""
        with torch.no_grad():
            for step in range(first, self.steps):
                for update in (*self.edge_updates[step].values(), self.node_updates[step]):
                    norm = update[-1]
                    norm.weight.zero_()
                    norm.bias.zero_()

    def _contact_indices(self, surfaces: int, device: torch.device) -> tuple[torch.Tensor, ...]:
        # Surface-major order: edge e * 9 + n goes from surface node e to robot node n.
        senders = torch.arange(surfaces, device=device).repeat_interleave(NUM_ROBOT_NODES)
        receivers = torch.arange(NUM_ROBOT_NODES, device=device).repeat(surfaces)
        return senders, receivers

    def forward(
        self,
        robot_nodes: torch.Tensor,
        environment_nodes: torch.Tensor,
        edges: dict[str, torch.Tensor],
        masks: dict[str, torch.Tensor],
        trace: list[dict[str, torch.Tensor]] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised features in, normalised ``(velocity changes, rest changes)`` out.

        ``trace``, if given, receives the node and edge latents after encoding and after
        every message-passing step (for tests and debugging).
        """
        batch = robot_nodes.shape[0]
        surfaces = environment_nodes.shape[1]
        robot = self.robot_encoder(robot_nodes)  # [B, 9, D]
        environment = self.environment_encoder(environment_nodes)  # [B, E, D], static
        latents = {kind: self.edge_encoders[kind](edges[kind]) for kind in self.EDGE_TYPES}
        contact_senders, contact_receivers = self._contact_indices(surfaces, robot.device)
        weights = {
            kind: masks[kind].unsqueeze(-1).to(robot.dtype)
            for kind in self.EDGE_TYPES
            if kind in masks
        }
        if trace is not None:
            trace.append({"nodes": robot.clone(), **{k: v.clone() for k, v in latents.items()}})
        for step in range(self.steps):
            aggregates = []
            for kind in self.EDGE_TYPES:
                if kind == "contact":
                    sender_latent = environment[:, contact_senders]
                    receivers = contact_receivers
                else:
                    sender_latent = robot[:, getattr(self, f"{kind}_senders")]
                    receivers = getattr(self, f"{kind}_receivers")
                receiver_latent = robot[:, receivers]
                update = self.edge_updates[step][kind](
                    torch.cat([latents[kind], sender_latent, receiver_latent], dim=-1)
                )
                latents[kind] = latents[kind] + update
                message = latents[kind] * weights[kind] if kind in weights else latents[kind]
                aggregate = robot.new_zeros(batch, NUM_ROBOT_NODES, self.latent)
                aggregate.index_add_(1, receivers, message)
                aggregates.append(aggregate)
            robot = robot + self.node_updates[step](torch.cat([robot, *aggregates], dim=-1))
            if trace is not None:
                trace.append({"nodes": robot.clone(), **{k: v.clone() for k, v in latents.items()}})
        return self.decode(robot, latents["cable"])

    def decode(self, robot: torch.Tensor, cable: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Robot node latents ``[B, 9, D]`` and cable edge latents ``[B, 18, D]`` to the
        normalised ``(velocity changes [B, h, 6, 3], rest changes [B, h, 6])``."""
        batch = robot.shape[0]
        velocity = self.velocity_decoder(robot.index_select(1, self.end_cap_nodes))  # [B, 6, 3h]
        velocity = velocity.reshape(batch, 6, self.horizon, 3).transpose(1, 2)
        pair = torch.cat(
            [cable[:, :NUM_ACTUATED], cable[:, NUM_CABLES : NUM_CABLES + NUM_ACTUATED]], -1
        )
        rest = self.rest_decoder(pair).transpose(1, 2)  # [B, h, 6]
        return velocity, rest

    def forward_live(
        self,
        robot_nodes: torch.Tensor,
        environment: torch.Tensor,
        edges: dict[str, torch.Tensor],
        contact_index: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
        self_index: tuple[torch.Tensor, torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``forward`` over the live contact and self-collision edges only (the same
        result: masked edges carry no message, and nothing else reads their latents).

        ``environment``: the encoded environment nodes ``[B, E, D]`` (static over a
        rollout, so encoded once); ``edges["contact"]`` ``[L, F]`` with ``contact_index =
        (sample, surface, node)`` ``[L]`` each; ``edges["self"]`` ``[S, F]`` with
        ``self_index = (sample, edge)`` ``[S]`` each (``edge`` in ``0..5``); body and cable
        edges dense as in ``forward``.
        """
        batch = robot_nodes.shape[0]
        robot = apply_mlp(self.robot_encoder, robot_nodes)  # [B, 9, D]
        latents = {
            kind: apply_mlp(self.edge_encoders[kind], edges[kind]) for kind in self.EDGE_TYPES
        }
        # Sparse edge types: rows of the flat robot latents [B * 9, D] they connect.
        sample, surface, node = contact_index
        contact_receivers = sample * NUM_ROBOT_NODES + node
        contact_senders = environment[sample, surface]  # [L, D], static over the steps
        self_sample, self_edge = self_index
        self_base = self_sample * NUM_ROBOT_NODES
        self_senders = self_base + self.self_senders.index_select(0, self_edge)
        self_receivers = self_base + self.self_receivers.index_select(0, self_edge)
        dense: dict[str, torch.Tensor] = {}  # body and cable MLP inputs, made at step 0
        # The sparse MLP inputs [L or S, 3 D], likewise one buffer each from step 0: the
        # latent in the first third (updated in place), the gathered node latents after it
        # (the contact senders, static environment latents, are written once).
        sparse: dict[str, torch.Tensor] = {}
        d = self.latent
        for step in range(self.steps):
            flat = robot.reshape(batch * NUM_ROBOT_NODES, self.latent)
            aggregates = []
            for kind in self.EDGE_TYPES:
                if kind in ("contact", "self"):
                    receivers = contact_receivers if kind == "contact" else self_receivers
                    buffer = sparse.get(kind)
                    if buffer is None:
                        senders = (
                            contact_senders
                            if kind == "contact"
                            else flat.index_select(0, self_senders)
                        )
                        buffer = torch.cat(
                            [latents[kind], senders, flat.index_select(0, receivers)], -1
                        )
                        sparse[kind] = buffer
                    else:
                        if kind == "self":
                            torch.index_select(flat, 0, self_senders, out=buffer[:, d : 2 * d])
                        torch.index_select(flat, 0, receivers, out=buffer[:, 2 * d :])
                    update = apply_mlp(self.edge_updates[step][kind], buffer)
                    latent = buffer[:, :d]
                    latent.add_(update)
                    aggregate = robot.new_zeros(batch * NUM_ROBOT_NODES, self.latent)
                    aggregate.index_add_(0, receivers, latent)
                    aggregates.append(aggregate.reshape(batch, NUM_ROBOT_NODES, self.latent))
                    continue
                senders = getattr(self, f"{kind}_senders")
                receivers = getattr(self, f"{kind}_receivers")
                # The MLP's input [B, E, 3 D] is one buffer, made by the first step: the
                # latent lives in its first third (updated in place), the gathers fill the
                # others (index_select: robot[:, senders]'s values, faster) at later steps.
                buffer = dense.get(kind)
                if buffer is None:  # the first step makes it
                    buffer = torch.cat(
                        [
                            latents[kind],
                            robot.index_select(1, senders),
                            robot.index_select(1, receivers),
                        ],
                        dim=-1,
                    )
                    dense[kind] = buffer
                else:
                    torch.index_select(robot, 1, senders, out=buffer[..., d : 2 * d])
                    torch.index_select(robot, 1, receivers, out=buffer[..., 2 * d :])
                update = apply_mlp(self.edge_updates[step][kind], buffer)
                latent = buffer[..., :d]
                latent.add_(update)
                aggregate = robot.new_zeros(batch, NUM_ROBOT_NODES, self.latent)
                aggregate.index_add_(1, receivers, latent)
                aggregates.append(aggregate)
            robot = robot + apply_mlp(
                self.node_updates[step], torch.cat([robot, *aggregates], dim=-1)
            )
        return self.decode(robot, dense["cable"][..., : self.latent])
