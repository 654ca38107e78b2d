"""The GNN as a dynamics model: beliefs from observations, steps, batched rollouts, and
``GNNDynamics``, the GNN as the controllers' ``BatchedDynamics``.

Physics post-processing lives here: decoded velocity changes are de-normalised, summed
into velocities and positions, and the rods are kept rigid (each rod's end caps are put
back at the rod's length about their midpoint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from tensegrity_mpc.courses import Course
from tensegrity_mpc.interfaces import ObservationHistory, Prediction
from tensegrity_mpc.model.config import ModelConfig
from tensegrity_mpc.model.environment import EnvironmentTensors
from tensegrity_mpc.model.graph import (
    Graph,
    LiveGraph,
    RobotState,
    Surfaces,
    build_graph,
    build_live_graph,
    environment_node_features,
    feature_sizes,
)
from tensegrity_mpc.model.network import EncodeProcessDecode, Normalizer
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES, RobotParameters

STIFFNESS_SCALE = 1000.0  # N/m: cable stiffness enters the graph divided by this


__all__ = ["GNNDynamics", "GNNModel", "Prediction", "StepOutput", "state_from_history"]


@dataclass
class StepOutput:
    end_caps: torch.Tensor  # [B, h, 6, 3]
    velocities: torch.Tensor  # [B, h, 6, 3]
    rest_lengths: torch.Tensor  # [B, h, 6]
    state: RobotState  # after the h steps
    velocity_change: torch.Tensor  # [B, h, 6, 3] normalised, as decoded
    rest_change: torch.Tensor  # [B, h, 6] normalised, as decoded


def rigid_rods(end_caps: torch.Tensor, rod_length: float) -> torch.Tensor:
    """End caps ``[..., 6, 3]`` moved so every rod has length ``rod_length`` about its middle."""
    left, right = end_caps[..., 0::2, :], end_caps[..., 1::2, :]
    middle = 0.5 * (left + right)
    axis = right - left
    axis = axis / torch.sqrt((axis * axis).sum(-1, keepdim=True) + 1e-18)
    half = 0.5 * rod_length * axis
    out = torch.stack([middle - half, middle + half], dim=-2)
    return out.reshape(end_caps.shape)


class GNNModel(nn.Module):
    """Encode-process-decode GNN with its normalisers and the robot's constants."""

    NORMALIZED_FEATURES = ("robot_nodes", "body_edges", "cable_edges", "contact_edges")

    def __init__(self, config: ModelConfig, params: RobotParameters) -> None:
        super().__init__()
        self.config = config
        self.params = params
        self.settings = config.graph_settings()
        sizes = feature_sizes(self.settings)
        self.normalizers = nn.ModuleDict(
            {
                "robot_nodes": Normalizer(sizes["robot_nodes"]),
                "body_edges": Normalizer(sizes["body_edges"]),
                "cable_edges": Normalizer(sizes["cable_edges"]),
                "contact_edges": Normalizer(sizes["contact_edges"]),
                "self_edges": Normalizer(sizes["contact_edges"]),
                "velocity_change": Normalizer(3, std_floor=1e-5),
                "rest_change": Normalizer(1, std_floor=1e-6),
            }
        )
        self.network = EncodeProcessDecode(
            sizes, config.latent, config.message_passing_steps, config.horizon
        )
        stiffness = [params.actuated_stiffness] * 6 + [params.passive_stiffness] * 3
        self.register_buffer(
            "stiffness", torch.tensor(stiffness) / STIFFNESS_SCALE, persistent=False
        )
        self.register_buffer(
            "passive_rest_lengths",
            torch.from_numpy(params.passive_rest_lengths()),
            persistent=False,
        )

    @property
    def horizon(self) -> int:
        return self.config.horizon

    @property
    def dt(self) -> float:
        return self.params.control_period

    def graph(
        self, state: RobotState, future_commands: torch.Tensor, environment: EnvironmentTensors
    ) -> Graph:
        return build_graph(state, future_commands, environment, **self.graph_constants())

    def graph_constants(self) -> dict:
        """The graph builders' arguments that the model fixes: settings and robot sizes."""
        return {
            "settings": self.settings,
            "rod_radius": self.params.rod_radius,
            "end_cap_radius": self.params.end_cap_radius,
            "passive_rest_lengths": self.passive_rest_lengths,
            "stiffness": self.stiffness,
        }

    def accumulate_statistics(self, graph: Graph) -> None:
        """Add a graph's features to the input normalisers' statistics."""
        self.normalizers["robot_nodes"].accumulate(graph.robot_nodes)
        self.normalizers["body_edges"].accumulate(graph.body_edges)
        self.normalizers["cable_edges"].accumulate(graph.cable_edges)
        if graph.contact_mask.any():
            self.normalizers["contact_edges"].accumulate(graph.contact_edges, graph.contact_mask)
        if graph.self_mask.any():
            self.normalizers["self_edges"].accumulate(graph.self_edges, graph.self_mask)

    def normalized_edges(self, graph: Graph | LiveGraph) -> dict[str, torch.Tensor]:
        """Every edge type's features, normalised (dense or live-only alike)."""
        n = self.normalizers
        return {
            "body": n["body_edges"](graph.body_edges),
            "cable": n["cable_edges"](graph.cable_edges),
            "contact": n["contact_edges"](graph.contact_edges),
            "self": n["self_edges"](graph.self_edges),
        }

    def decode(self, graph: Graph) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised ``(velocity changes [B, h, 6, 3], rest changes [B, h, 6])``."""
        n = self.normalizers
        edges = self.normalized_edges(graph)
        masks = {"contact": graph.contact_mask, "self": graph.self_mask}
        return self.network(
            n["robot_nodes"](graph.robot_nodes), graph.environment_nodes, edges, masks
        )

    def step(
        self, state: RobotState, future_commands: torch.Tensor, environment: EnvironmentTensors
    ) -> StepOutput:
        """Predict ``h`` control steps from ``state`` under ``future_commands`` ``[B, h, 6]``
        (the reference path: every contact edge candidate through the network; training
        and the step-wise dynamics use it)."""
        graph = self.graph(state, future_commands, environment)
        velocity_change, rest_change = self.decode(graph)
        return self.integrate(state, future_commands, velocity_change, rest_change)

    def prepare_live(self, environment: EnvironmentTensors) -> LiveEnvironment | None:
        """What ``step_live`` needs of ``environment`` ``[B, E, ...]``, computed once per
        rollout (the surfaces split into plane and box rows, the encoded environment
        nodes); ``None`` where the samples' surfaces differ in kind."""
        surfaces = Surfaces.prepare(environment)
        if surfaces is None:
            return None
        nodes = environment_node_features(environment, environment.centers.dtype)
        encoded = self.network.environment_encoder(nodes)
        return LiveEnvironment(surfaces, encoded)

    def step_live(
        self, state: RobotState, future_commands: torch.Tensor, live: LiveEnvironment
    ) -> StepOutput:
        """``step`` with the live contact edges only (``build_live_graph``,
        ``EncodeProcessDecode.forward_live``): the same prediction within float rounding,
        for less work. ``live`` from ``prepare_live``."""
        graph = build_live_graph(state, future_commands, live.surfaces, **self.graph_constants())
        edges = self.normalized_edges(graph)
        contact_index = (graph.contact_sample, graph.contact_surface, graph.contact_node)
        velocity_change, rest_change = self.network.forward_live(
            self.normalizers["robot_nodes"](graph.robot_nodes),
            live.encoded_environment,
            edges,
            contact_index,
            (graph.self_sample, graph.self_edge),
        )
        return self.integrate(state, future_commands, velocity_change, rest_change)

    def motor_rest_lengths(
        self, rest_lengths: torch.Tensor, future_commands: torch.Tensor
    ) -> torch.Tensor:
        """Rest lengths ``[B, h, 6]`` (m) after each of the commands ``[B, h, 6]`` (in [-1, 1])
        from ``rest_lengths`` ``[B, 6]``, by the simulator's motor model: a command ``u``
        reels the cable in at ``u * max_cable_speed`` for one control period, and the winch
        stops at its limits (``sim.mjcf``'s integrator actuators; the motion within a period
        is monotone, so clamping once per period is clamping at every physics step)."""
        low, high = self.params.min_rest_length, self.params.max_rest_length
        steps = -future_commands.clamp(-1.0, 1.0) * (self.params.max_cable_speed * self.dt)
        rest = rest_lengths.unsqueeze(1) + torch.cumsum(steps, dim=1)
        if bool(((rest >= low) & (rest <= high)).all()):
            return rest  # no winch reached a limit: the sum is exact
        # Some winch stopped at a limit: clamp step by step (h small steps, rarely taken).
        current, out = rest_lengths, []
        for k in range(steps.shape[1]):
            current = (current + steps[:, k]).clamp(low, high)
            out.append(current)
        return torch.stack(out, dim=1)

    def integrate(
        self,
        state: RobotState,
        future_commands: torch.Tensor,
        velocity_change: torch.Tensor,
        rest_change: torch.Tensor,
    ) -> StepOutput:
        """Physics post-processing of the decoded, normalised changes ``[B, h, 6, 3]`` and
        ``[B, h, 6]``: velocities, positions, rigid rods, clamped rest lengths."""
        dv = self.normalizers["velocity_change"].inverse(velocity_change)
        dl = self.normalizers["rest_change"].inverse(rest_change.unsqueeze(-1)).squeeze(-1)
        velocities = state.velocities.unsqueeze(1) + torch.cumsum(dv, dim=1)
        end_caps = state.end_caps.unsqueeze(1) + self.dt * torch.cumsum(velocities, dim=1)
        end_caps = rigid_rods(end_caps, self.params.rod_length)
        if self.config.exact_rest_lengths:
            rest = self.motor_rest_lengths(state.rest_lengths, future_commands)
        else:
            rest = state.rest_lengths.unsqueeze(1) + torch.cumsum(dl, dim=1)
            rest = rest.clamp(self.params.min_rest_length, self.params.max_rest_length)
        history = torch.cat([state.command_history, future_commands], dim=1)
        history = history[:, history.shape[1] - state.command_history.shape[1] :]
        new_state = RobotState(
            end_caps=end_caps[:, -1],
            velocities=velocities[:, -1],
            rest_lengths=rest[:, -1],
            command_history=history,
        )
        return StepOutput(end_caps, velocities, rest, new_state, velocity_change, rest_change)

    def rollout(
        self,
        state: RobotState,
        controls: torch.Tensor,
        environment: EnvironmentTensors,
        fast: bool = True,
    ) -> Prediction:
        """Roll ``controls`` ``[B, T, 6]`` out from ``state``: ``ceil(T / h)`` model calls.

        ``fast`` (the default) sends only the live contact edges through the network
        (``step_live``); ``fast=False`` is the reference path (``step``), kept to check
        the fast one against."""
        batch, steps, _ = controls.shape
        h = self.horizon
        calls = -(-steps // h)
        padded = steps if steps % h == 0 else calls * h
        if padded != steps:
            pad = controls[:, -1:].expand(batch, padded - steps, NUM_ACTUATED_CABLES)
            controls = torch.cat([controls, pad], dim=1)
        live = self.prepare_live(environment) if fast else None
        end_caps, rest = [], []
        for call in range(calls):
            commands = controls[:, call * h : (call + 1) * h]
            if live is None:
                output = self.step(state, commands, environment)
            else:
                output = self.step_live(state, commands, live)
            end_caps.append(output.end_caps)
            rest.append(output.rest_lengths)
            state = output.state
        return Prediction(
            end_caps=torch.cat(end_caps, dim=1)[:, :steps],
            rest_lengths=torch.cat(rest, dim=1)[:, :steps],
        )


@dataclass
class LiveEnvironment:
    """A rollout's environment prepared for ``GNNModel.step_live``."""

    surfaces: Surfaces
    encoded_environment: torch.Tensor  # [B, E, D] environment node latents


def state_from_history(
    end_caps: np.ndarray | torch.Tensor,
    rest_lengths: np.ndarray | torch.Tensor,
    commands: np.ndarray | torch.Tensor,
    command_history: int,
    dt: float,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
) -> RobotState:
    """A belief from observations: end caps ``[B, K, 6, 3]`` (K >= 2, oldest first), the
    latest encoder rest lengths ``[B, 6]``, and past commands ``[B, C', 6]`` (oldest first;
    the last ``command_history`` are used, zero-padded in front when fewer).

    Velocities are the backward difference of the last two observations, the same
    estimator the model was trained with.
    """
    caps = torch.as_tensor(end_caps, dtype=dtype, device=device)
    rest = torch.as_tensor(rest_lengths, dtype=dtype, device=device)
    past = torch.as_tensor(commands, dtype=dtype, device=device)
    if caps.shape[1] < 2:
        raise ValueError("need at least two observations for a velocity")
    velocities = (caps[:, -1] - caps[:, -2]) / dt
    if past.shape[1] >= command_history:
        history = past[:, past.shape[1] - command_history :]
    else:
        pad = past.new_zeros(past.shape[0], command_history - past.shape[1], NUM_ACTUATED_CABLES)
        history = torch.cat([pad, past], dim=1)
    return RobotState(
        end_caps=caps[:, -1], velocities=velocities, rest_lengths=rest, command_history=history
    )


class GNNDynamics:
    """The GNN as ``BatchedDynamics`` on one course, for ``samples`` rollouts at a time.

    The belief is built from observations only (the last two end-cap observations, the
    latest encoder readings and the model's command history), repeated for every sample.
    ``device``: where the model runs (``"cpu"`` or ``"cuda"``); predictions stay there.
    """

    def __init__(self, model: GNNModel, course: Course, samples: int, device: str = "cpu") -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device)
        self.command_history = model.config.command_history
        self.control_period = model.dt
        environment = model.config.environment(course)
        self.environment = environment.to(self.device, torch.float32).expand(samples)
        self.samples = samples

    def belief(self, history: ObservationHistory) -> RobotState:
        """The robot state ``[samples, ...]`` the rollouts start from."""
        observations = history.observations
        caps = np.stack([o.end_caps for o in observations])[None].repeat(self.samples, 0)
        rest = np.repeat(observations[-1].rest_lengths[None], self.samples, 0)
        commands = history.command_array()[None].repeat(self.samples, 0)
        return state_from_history(
            caps,
            rest,
            commands,
            self.model.config.command_history,
            self.model.dt,
            device=self.device,
        )

    def rollout(self, belief: RobotState, controls: torch.Tensor) -> Prediction:
        """``controls`` ``[samples, T, 6]`` -> ``Prediction`` ``[samples, T, ...]``."""
        return self.model.rollout(belief, controls.float(), self.environment)
