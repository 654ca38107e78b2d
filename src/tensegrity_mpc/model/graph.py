"""The robot's graph and its features, computed from an observed state: physics pre-processing.

Nodes: 9 robot nodes (per rod ``i``: ``3i`` left end cap, ``3i+1`` centre, ``3i+2`` right
end cap; positions from the end caps because rods are rigid), then ``E`` environment
nodes (the ground and the course's boxes; the ground is the plane z = 0 or, on terrain,
the heightfield's tangent plane under each node). Edges, all of fixed count:

- body: within each rod, (left, centre), (centre, right), (left, right), both ways (18);
- cable: the 6 actuated cables and 3 tendons, both ways (18);
- contact: every environment node to every robot node (``9 E`` candidates); an edge is
  live (mask) only when the signed distance is below ``contact_threshold``;
- self: between the rods' centre nodes, both ways (6), live below the threshold.

Nothing here reads MuJoCo's hidden state: only end caps, their velocities (finite
differences of observations), encoder rest lengths and commands.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from tensegrity_mpc.model import contact, terrain_contact
from tensegrity_mpc.model.environment import KINDS, EnvironmentTensors
from tensegrity_mpc.robot import ACTUATED_CABLE_END_CAPS, PASSIVE_TENDON_END_CAPS

NUM_ROBOT_NODES = 9
CAPSULE_BOX_ITERATIONS = 16  # ternary-search steps of the rods against boxes (both paths)
END_CAP_NODES = (0, 2, 3, 5, 6, 8)  # node of end cap e = 3 (e // 2) + 2 (e % 2)
CENTRE_NODES = (1, 4, 7)
ROD_PAIRS = ((0, 1), (0, 2), (1, 2))


def end_cap_node(index: int) -> int:
    return 3 * (index // 2) + 2 * (index % 2)


def _both_ways(pairs: list[tuple[int, int]]) -> tuple[list[int], list[int]]:
    senders = [a for a, b in pairs] + [b for a, b in pairs]
    receivers = [b for a, b in pairs] + [a for a, b in pairs]
    return senders, receivers


BODY_PAIRS = [(3 * r + a, 3 * r + b) for r in range(3) for a, b in ((0, 1), (1, 2), (0, 2))]
BODY_SENDERS, BODY_RECEIVERS = _both_ways(BODY_PAIRS)
CABLE_PAIRS = [
    (end_cap_node(a), end_cap_node(b)) for a, b in ACTUATED_CABLE_END_CAPS + PASSIVE_TENDON_END_CAPS
]
CABLE_SENDERS, CABLE_RECEIVERS = _both_ways(CABLE_PAIRS)
SELF_PAIRS = [(CENTRE_NODES[a], CENTRE_NODES[b]) for a, b in ROD_PAIRS]
SELF_SENDERS, SELF_RECEIVERS = _both_ways(SELF_PAIRS)
# Index tensors of the rod pairs (made once: the graph is built at every model call).
_FIRST_RODS = torch.tensor([a for a, _ in ROD_PAIRS])
_SECOND_RODS = torch.tensor([b for _, b in ROD_PAIRS])
_FIRST_CENTRES = torch.tensor([CENTRE_NODES[a] for a, _ in ROD_PAIRS])
_SECOND_CENTRES = torch.tensor([CENTRE_NODES[b] for _, b in ROD_PAIRS])
# Contact features seen from the other object: distance and normal speed kept, normal and
# tangential velocity reversed.
_BACKWARD_SIGNS = torch.tensor([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])
_NODE_TYPES = torch.eye(3).repeat(3, 1)  # [9, 3] one-hot: left end cap, centre, right end cap
NUM_CABLES = 9
NUM_ACTUATED = 6
_BODY_SENDERS, _BODY_RECEIVERS = torch.tensor(BODY_SENDERS), torch.tensor(BODY_RECEIVERS)
_CABLE_SENDERS, _CABLE_RECEIVERS = torch.tensor(CABLE_SENDERS), torch.tensor(CABLE_RECEIVERS)


def _on(index: torch.Tensor, device: torch.device) -> torch.Tensor:
    """A constant index tensor on ``device`` (no copy, no dispatch where it already is)."""
    return index if index.device == device else index.to(device)


# Robot node n as a row of "the 6 end caps, then the 3 rod centres" (the fast path's order).
_NODE_FROM_GROUPED = torch.tensor(
    [END_CAP_NODES.index(n) if n in END_CAP_NODES else 6 + CENTRE_NODES.index(n) for n in range(9)]
)


@dataclass(frozen=True)
class GraphSettings:
    """What the graph contains (the variants of the paper's ablation differ here)."""

    command_history: int  # past commands on each actuated cable edge
    horizon: int  # h: future commands on each edge, and steps predicted per call
    contact_threshold: float  # m: contact edges live below this signed distance
    distance_clamp: float  # m: node distance features are clamped at this
    nearest_surfaces: int  # k: smallest distances per node
    contact_edges: bool
    distance_features: bool
    flat_ground_only: bool


@dataclass
class RobotState:
    """What the model knows of the robot at one instant (batched ``[B, ...]``, SI units)."""

    end_caps: torch.Tensor  # [B, 6, 3] m
    velocities: torch.Tensor  # [B, 6, 3] m/s
    rest_lengths: torch.Tensor  # [B, 6] m, actuated cables
    command_history: torch.Tensor  # [B, C, 6], oldest first


@dataclass
class Graph:
    robot_nodes: torch.Tensor  # [B, 9, F_robot]
    environment_nodes: torch.Tensor  # [B, E, F_env]
    body_edges: torch.Tensor  # [B, 18, F_body]
    cable_edges: torch.Tensor  # [B, 18, F_cable]
    contact_edges: torch.Tensor  # [B, 9E, F_contact]
    contact_mask: torch.Tensor  # [B, 9E]
    self_edges: torch.Tensor  # [B, 6, F_contact]
    self_mask: torch.Tensor  # [B, 6]


def feature_sizes(settings: GraphSettings) -> dict[str, int]:
    distances = settings.nearest_surfaces + 1 if settings.distance_features else 0
    return {
        "robot_nodes": 3 + 3 + distances,
        "environment_nodes": len(KINDS),
        "body_edges": 4,
        "cable_edges": 8 + settings.command_history + settings.horizon,
        "contact_edges": 8,
    }


def node_positions(end_caps: torch.Tensor) -> torch.Tensor:
    """Robot node positions ``[B, 9, 3]`` from end caps ``[B, 6, 3]``."""
    left, right = end_caps[:, 0::2], end_caps[:, 1::2]
    return torch.stack([left, 0.5 * (left + right), right], dim=2).reshape(-1, 9, 3)


def _plane_or_box_sphere(
    points: torch.Tensor, radius: float, environment: EnvironmentTensors
) -> contact.Contact:
    """Spheres ``[B, N, 3]`` against every surface: ``[B, N, E]``."""
    centers = points.unsqueeze(2)
    radius_tensor = torch.full(centers.shape[:-1], radius, dtype=points.dtype, device=points.device)
    if environment.terrain is None:
        up = torch.zeros_like(centers)
        up[..., 2] = 1.0
        plane = contact.sphere_plane(centers, radius_tensor, up, torch.zeros_like(radius_tensor))
    else:
        plane = terrain_contact.sphere_terrain(centers, radius_tensor, environment.terrain)
    box = contact.sphere_box(
        centers,
        radius_tensor,
        environment.centers.unsqueeze(1),
        environment.rotations.unsqueeze(1),
        environment.half_sizes.unsqueeze(1),
    )
    return contact._select(environment.is_plane.unsqueeze(1).expand_as(box.distance), plane, box)


def _plane_or_box_capsule(
    left: torch.Tensor, right: torch.Tensor, radius: float, environment: EnvironmentTensors
) -> contact.Contact:
    """Capsules ``[B, 3, 3]`` (ends) against every surface: ``[B, 3, E]``."""
    a0, a1 = left.unsqueeze(2), right.unsqueeze(2)
    shape = torch.broadcast_shapes(a0.shape[:-1], environment.kinds.unsqueeze(1).shape)
    radius_tensor = torch.full(shape, radius, dtype=left.dtype, device=left.device)
    if environment.terrain is None:
        up = torch.zeros(*shape, 3, dtype=left.dtype, device=left.device)
        up[..., 2] = 1.0
        plane = contact.capsule_plane(a0, a1, radius_tensor, up, torch.zeros_like(radius_tensor))
    else:
        ground = terrain_contact.capsule_terrain(
            a0, a1, radius_tensor[..., :1], environment.terrain
        )  # [B, 3, 1]: one ground, broadcast over the surfaces
        plane = contact.Contact(*(value.expand(*shape, *value.shape[3:]) for value in ground))
    box = contact.capsule_box(
        a0,
        a1,
        radius_tensor,
        environment.centers.unsqueeze(1),
        environment.rotations.unsqueeze(1),
        environment.half_sizes.unsqueeze(1),
        iterations=CAPSULE_BOX_ITERATIONS,
    )
    return contact._select(environment.is_plane.unsqueeze(1).expand(shape), plane, box)


def _contact_features(
    found: contact.Contact, velocity: torch.Tensor, threshold: float
) -> torch.Tensor:
    """``[..., 8]``: distance, normal (3), normal and tangential relative velocity (1 + 3)."""
    normal_speed = (velocity * found.normal).sum(-1, keepdim=True)
    tangential = velocity - normal_speed * found.normal
    distance = found.distance.clamp(max=threshold).unsqueeze(-1)
    return torch.cat([distance, found.normal, normal_speed, tangential], dim=-1)


def build_graph(
    state: RobotState,
    future_commands: torch.Tensor,
    environment: EnvironmentTensors,
    settings: GraphSettings,
    rod_radius: float,
    end_cap_radius: float,
    passive_rest_lengths: torch.Tensor,
    stiffness: torch.Tensor,
) -> Graph:
    """Features of the graph at ``state``; ``future_commands`` ``[B, h, 6]``.

    ``environment`` is batched ``[B, E, ...]``; ``passive_rest_lengths`` ``[3]`` (m) and
    ``stiffness`` ``[9]`` (N/m, scaled as the caller likes) describe the cables.
    """
    batch = state.end_caps.shape[0]
    dtype, device = state.end_caps.dtype, state.end_caps.device
    velocities = node_velocities(state.velocities)

    # Contacts: end caps as spheres, rods as capsules, against every surface.
    caps = _plane_or_box_sphere(state.end_caps, end_cap_radius, environment)  # [B, 6, E]
    rods = _plane_or_box_capsule(
        state.end_caps[:, 0::2], state.end_caps[:, 1::2], rod_radius, environment
    )  # [B, 3, E]
    surface_mask = environment.mask.unsqueeze(1)  # [B, 1, E]
    node_distance = torch.empty(batch, 9, environment.count, dtype=dtype, device=device)
    node_distance[:, list(END_CAP_NODES)] = caps.distance
    node_distance[:, list(CENTRE_NODES)] = rods.distance
    node_distance = torch.where(
        surface_mask, node_distance, torch.full_like(node_distance, settings.distance_clamp)
    )
    contact_features = torch.empty(batch, 9, environment.count, 8, dtype=dtype, device=device)
    contact_features[:, list(END_CAP_NODES)] = _contact_features(
        caps, state.velocities.unsqueeze(2), settings.contact_threshold
    )
    contact_features[:, list(CENTRE_NODES)] = _contact_features(
        rods, velocities[:, list(CENTRE_NODES)].unsqueeze(2), settings.contact_threshold
    )
    live = (node_distance < settings.contact_threshold) & surface_mask
    # Edge order: surface-major (all 9 robot nodes for surface 0, then surface 1, ...).
    contact_edges = contact_features.permute(0, 2, 1, 3).reshape(batch, -1, 8)
    contact_mask = live.permute(0, 2, 1).reshape(batch, -1)
    if not settings.contact_edges:
        contact_mask = torch.zeros_like(contact_mask)
    self_edges, self_mask, pair_distance = _self_contacts(state, velocities, settings, rod_radius)
    return Graph(
        robot_nodes=_robot_nodes(velocities, node_distance, pair_distance, settings),
        environment_nodes=environment_node_features(environment, dtype),
        body_edges=_body_edges(state.end_caps),
        cable_edges=_cable_edges(
            state, velocities, future_commands, passive_rest_lengths, stiffness
        ),
        contact_edges=contact_edges,
        contact_mask=contact_mask,
        self_edges=self_edges,
        self_mask=self_mask,
    )


def node_velocities(end_cap_velocities: torch.Tensor) -> torch.Tensor:
    """Robot node velocities ``[B, 9, 3]`` from the end caps' ``[B, 6, 3]``."""
    left, right = end_cap_velocities[:, 0::2], end_cap_velocities[:, 1::2]
    batch = end_cap_velocities.shape[0]
    return torch.stack([left, 0.5 * (left + right), right], dim=2).reshape(batch, 9, 3)


def _self_contacts(
    state: RobotState, velocities: torch.Tensor, settings: GraphSettings, rod_radius: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Self-collision between rods (capsules): edges ``[B, 6, 8]``, their mask ``[B, 6]``
    and the pair distances ``[B, 3]``."""
    batch = state.end_caps.shape[0]
    dtype, device = state.end_caps.dtype, state.end_caps.device
    radius = torch.full((batch, len(ROD_PAIRS)), rod_radius, dtype=dtype, device=device)
    # The three rod pairs at once ([B, 3]): one batched contact test instead of three.
    first, second = _on(_FIRST_RODS, device), _on(_SECOND_RODS, device)
    caps = state.end_caps
    found = contact.capsule_capsule(
        caps.index_select(1, 2 * first),
        caps.index_select(1, 2 * first + 1),
        radius,
        caps.index_select(1, 2 * second),
        caps.index_select(1, 2 * second + 1),
        radius,
    )
    relative = velocities.index_select(1, _on(_FIRST_CENTRES, device)) - velocities.index_select(
        1, _on(_SECOND_CENTRES, device)
    )
    forward = _contact_features(found, relative, settings.contact_threshold)  # [B, 3, 8]
    # The other direction: normal and relative velocities negated (times -1: exact).
    backward = forward * _on(_BACKWARD_SIGNS, device).to(dtype)
    self_edges = torch.cat([forward, backward], dim=1)  # [B, 6, 8]
    pair_distance = found.distance  # [B, 3]
    self_mask = (pair_distance < settings.contact_threshold).repeat(1, 2)
    if not settings.contact_edges:
        self_mask = torch.zeros_like(self_mask)
    return self_edges, self_mask, pair_distance


def _robot_nodes(
    velocities: torch.Tensor,
    node_distance: torch.Tensor,
    pair_distance: torch.Tensor,
    settings: GraphSettings,
) -> torch.Tensor:
    """Robot node features ``[B, 9, F]``: velocity, node type, and the distance features."""
    batch, dtype, device = velocities.shape[0], velocities.dtype, velocities.device
    node_type = _on(_NODE_TYPES, device).to(dtype).expand(batch, 9, 3)
    robot_parts = [velocities, node_type]
    if settings.distance_features:
        nearest = torch.topk(
            node_distance.clamp(max=settings.distance_clamp),
            k=min(settings.nearest_surfaces, node_distance.shape[-1]),
            dim=-1,
            largest=False,
        ).values
        if nearest.shape[-1] < settings.nearest_surfaces:
            pad = settings.nearest_surfaces - nearest.shape[-1]
            nearest = torch.cat(
                [nearest, nearest.new_full((batch, 9, pad), settings.distance_clamp)], -1
            )
        rod_self = torch.stack(
            [
                torch.minimum(pair_distance[:, 0], pair_distance[:, 1]),
                torch.minimum(pair_distance[:, 0], pair_distance[:, 2]),
                torch.minimum(pair_distance[:, 1], pair_distance[:, 2]),
            ],
            dim=1,
        ).clamp(max=settings.distance_clamp)
        robot_parts += [nearest, rod_self.repeat_interleave(3, dim=1).unsqueeze(-1)]
    return torch.cat(robot_parts, dim=-1)


def environment_node_features(environment: EnvironmentTensors, dtype: torch.dtype) -> torch.Tensor:
    """The environment nodes' features ``[B, E, len(KINDS)]``: one-hot surface kinds (static
    over a rollout: the fast path encodes them once)."""
    return torch.nn.functional.one_hot(environment.kinds, len(KINDS)).to(dtype)


def _body_edges(end_caps: torch.Tensor, positions: torch.Tensor | None = None) -> torch.Tensor:
    """Body edges ``[B, 18, 4]``: rigid offsets within each rod and their lengths
    (``positions``: the node positions ``[B, 9, 3]`` if the caller has them)."""
    positions = node_positions(end_caps) if positions is None else positions
    device = positions.device
    body_offset = positions.index_select(1, _on(_BODY_RECEIVERS, device)) - positions.index_select(
        1, _on(_BODY_SENDERS, device)
    )
    return torch.cat([body_offset, contact.safe_norm(body_offset, keepdim=True)], dim=-1)


def _cable_edges(
    state: RobotState,
    velocities: torch.Tensor,
    future_commands: torch.Tensor,
    passive_rest_lengths: torch.Tensor,
    stiffness: torch.Tensor,
    positions: torch.Tensor | None = None,
) -> torch.Tensor:
    """Cable edges ``[B, 18, 8 + C + h]`` (``positions``: the node positions ``[B, 9, 3]``
    if the caller has them)."""
    batch, dtype, device = velocities.shape[0], velocities.dtype, velocities.device
    positions = node_positions(state.end_caps) if positions is None else positions
    senders, receivers = _on(_CABLE_SENDERS, device), _on(_CABLE_RECEIVERS, device)
    offset = positions.index_select(1, receivers) - positions.index_select(1, senders)
    length = contact.safe_norm(offset, keepdim=True)  # [B, 18, 1]
    direction = offset / length
    relative_velocity = velocities.index_select(1, receivers) - velocities.index_select(1, senders)
    stretch_rate = (relative_velocity * direction).sum(-1, keepdim=True)
    rest = (
        torch.cat([state.rest_lengths, passive_rest_lengths.to(dtype).expand(batch, 3)], dim=1)
        .repeat(1, 2)
        .unsqueeze(-1)
    )
    cable_stiffness = stiffness.to(dtype).repeat(2).expand(batch, 18).unsqueeze(-1)
    commands = torch.cat([state.command_history, future_commands], dim=1)  # [B, C + h, 6]
    # Per edge: the cable's commands (actuated cables, both directions), zeros for tendons.
    per_cable = torch.zeros(batch, 2 * NUM_CABLES, commands.shape[1], dtype=dtype, device=device)
    per_cable[:, :NUM_ACTUATED] = commands.transpose(1, 2)
    per_cable[:, NUM_CABLES : NUM_CABLES + NUM_ACTUATED] = commands.transpose(1, 2)
    return torch.cat(
        [direction, length, rest, length - rest, stretch_rate, cable_stiffness, per_cable],
        dim=-1,
    )


def build_live_graph(
    state: RobotState,
    future_commands: torch.Tensor,
    surfaces: Surfaces,
    settings: GraphSettings,
    rod_radius: float,
    end_cap_radius: float,
    passive_rest_lengths: torch.Tensor,
    stiffness: torch.Tensor,
) -> LiveGraph:
    """``build_graph``'s features, with the contact edges that are live only (most of the
    ``9 E`` candidates are beyond the threshold and carry no message): the same values,
    less work for the network. ``surfaces`` from ``Surfaces.prepare``."""
    velocities = node_velocities(state.velocities)
    node_distance, contact_features = _surface_contacts(
        state, surfaces, settings, rod_radius, end_cap_radius, velocities
    )
    node_distance = torch.where(
        surfaces.live_surfaces,
        node_distance,
        torch.full_like(node_distance, settings.distance_clamp),
    )
    if settings.contact_edges:
        live = (node_distance < settings.contact_threshold) & surfaces.live_surfaces
        # Sample, then surface, then node: the reference graph's edge order.
        sample, surface, node = live.permute(0, 2, 1).nonzero(as_tuple=True)
    else:
        sample = surface = node = torch.zeros(0, dtype=torch.long, device=velocities.device)
    self_edges, self_mask, pair_distance = _self_contacts(state, velocities, settings, rod_radius)
    self_sample, self_edge = self_mask.nonzero(as_tuple=True)
    positions = node_positions(state.end_caps)
    return LiveGraph(
        robot_nodes=_robot_nodes(velocities, node_distance, pair_distance, settings),
        body_edges=_body_edges(state.end_caps, positions),
        cable_edges=_cable_edges(
            state, velocities, future_commands, passive_rest_lengths, stiffness, positions
        ),
        contact_edges=contact_features[sample, node, surface],
        contact_sample=sample,
        contact_surface=surface,
        contact_node=node,
        self_edges=self_edges[self_sample, self_edge],
        self_sample=self_sample,
        self_edge=self_edge,
    )


# The fast path: live contact edges only ------------------------------------------------


@dataclass
class Surfaces:
    """A rollout's environment, prepared once for ``build_live_graph``: the plane rows and
    the box rows (the same for every sample, as in MPPI, where one course is expanded over
    the batch) and the boxes' geometry ``[1, Eb, ...]``."""

    environment: EnvironmentTensors  # [B, E, ...]
    plane_rows: torch.Tensor  # [Ep] long
    box_rows: torch.Tensor  # [Eb] long
    box_centers: torch.Tensor  # [1, 1, Eb, 3] m (broadcast over samples and robot nodes)
    box_rotations: torch.Tensor  # [1, 1, Eb, 3, 3]
    box_half_sizes: torch.Tensor  # [1, 1, Eb, 3] m
    live_surfaces: torch.Tensor  # [B, 1, E] bool: real surfaces (not padding)
    node_order: torch.Tensor  # [9] long: robot node n is row node_order[n] of "caps, centres"
    up: torch.Tensor  # [3] the plane z = 0's normal
    column_order: torch.Tensor | None = None  # [E]: surface e is column e of "planes, boxes"
    terrain: terrain_contact.TerrainTensors | None = None  # the ground, where not z = 0

    @classmethod
    def prepare(cls, environment: EnvironmentTensors) -> Surfaces | None:
        """``None`` when the samples' surfaces differ in kind (then the reference graph
        is used)."""
        kinds = environment.kinds
        if kinds.dim() != 2 or not bool((kinds == kinds[:1]).all()):
            return None
        plane = kinds[0] == 0
        plane_rows = plane.nonzero().squeeze(-1)
        box_rows = (~plane).nonzero().squeeze(-1)
        first = (slice(0, 1),)
        device = kinds.device
        grouped = torch.cat([plane_rows, box_rows])
        in_order = bool((grouped == torch.arange(len(grouped), device=device)).all())
        up = torch.zeros(3, dtype=environment.centers.dtype, device=device)
        up[2] = 1.0
        return cls(
            environment=environment,
            plane_rows=plane_rows,
            box_rows=box_rows,
            box_centers=environment.centers[first][:, box_rows].unsqueeze(1),
            box_rotations=environment.rotations[first][:, box_rows].unsqueeze(1),
            box_half_sizes=environment.half_sizes[first][:, box_rows].unsqueeze(1),
            live_surfaces=environment.mask.unsqueeze(1),
            node_order=_NODE_FROM_GROUPED.to(device),
            up=up,
            column_order=None if in_order else torch.argsort(grouped),
            terrain=environment.terrain,
        )


@dataclass
class LiveGraph:
    """``Graph`` with the contact and self-collision edges that are live only, as flat
    lists over the batch: ``contact_edges`` ``[L, F_contact]`` from surface
    ``contact_surface`` ``[L]`` to robot node ``contact_node`` ``[L]`` of sample
    ``contact_sample`` ``[L]``, in the reference graph's edge order (sample, then surface,
    then node); ``self_edges`` ``[S, F_contact]``, edge ``self_edge`` of ``self_sample``."""

    robot_nodes: torch.Tensor  # [B, 9, F_robot]
    body_edges: torch.Tensor  # [B, 18, F_body]
    cable_edges: torch.Tensor  # [B, 18, F_cable]
    contact_edges: torch.Tensor  # [L, F_contact]
    contact_sample: torch.Tensor  # [L] long
    contact_surface: torch.Tensor  # [L] long
    contact_node: torch.Tensor  # [L] long
    self_edges: torch.Tensor  # [S, F_contact] the live self-collision edges
    self_sample: torch.Tensor  # [S] long
    self_edge: torch.Tensor  # [S] long, which of the 6 (SELF_SENDERS / SELF_RECEIVERS)


def _surface_contacts(
    state: RobotState,
    surfaces: Surfaces,
    settings: GraphSettings,
    rod_radius: float,
    end_cap_radius: float,
    velocities: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Distances ``[B, 9, E]`` and contact features ``[B, 9, E, 8]`` of every robot node to
    every surface, the same values as ``build_graph``'s: spheres and capsules against the
    plane rows by the plane rule and against the box rows by the box rule only.

    Computed with the robot nodes grouped (the 6 end caps, then the 3 rod centres) and the
    surfaces grouped (plane rows, then box rows), so that each rule runs once for all nine
    nodes; one gather puts nodes and surfaces back in the graph's order at the end. Every
    value is computed by the same operations as before the grouping (the same bits)."""
    batch = state.end_caps.shape[0]
    left, right = state.end_caps[:, 0::2], state.end_caps[:, 1::2]
    distances: list[torch.Tensor] = []  # column blocks [B, 9, E_block], nodes grouped
    normals: list[torch.Tensor] = []  # [B, 9, E_block, 3]
    planes = len(surfaces.plane_rows)
    if planes and surfaces.terrain is not None:
        # The heightfield: each end cap as a sphere, each rod as a capsule.
        cap_radius = state.end_caps.new_full((batch, 6), end_cap_radius)
        rod_radii = state.end_caps.new_full((batch, 3), rod_radius)
        cap = terrain_contact.sphere_terrain(state.end_caps, cap_radius, surfaces.terrain)
        rod = terrain_contact.capsule_terrain(left, right, rod_radii, surfaces.terrain)
        ground = torch.cat([cap.distance, rod.distance], dim=1).unsqueeze(-1)  # [B, 9, 1]
        ground_normal = torch.cat([cap.normal, rod.normal], dim=1).unsqueeze(-2)
        distances.append(ground.expand(-1, -1, planes))
        normals.append(ground_normal.expand(-1, -1, planes, -1))
    elif planes:
        # The plane z = 0 with normal +z: the height of the centre minus the radius.
        cap_height = state.end_caps[..., 2:3] - end_cap_radius  # [B, 6, 1]
        rod_height = torch.minimum(left[..., 2:3], right[..., 2:3]) - rod_radius  # [B, 3, 1]
        distances.append(torch.cat([cap_height, rod_height], dim=1).expand(-1, -1, planes))
        normals.append(surfaces.up.expand(batch, 9, planes, 3))
    if len(surfaces.box_rows):
        box = (surfaces.box_centers, surfaces.box_rotations, surfaces.box_half_sizes)
        # The end caps and the rod centres against the boxes in one evaluation (radius 0,
        # subtracted after: x - 0 - r is x - r to the bit).
        centre = 0.5 * (left + right)
        points = torch.cat([state.end_caps, centre], dim=1).unsqueeze(2)  # [B, 9, 1, 3]
        point_distance, point_normal = contact.sphere_box_distance_normal(points, 0.0, *box)
        cap_distance = point_distance[:, :6] - end_cap_radius
        # A lower bound first (distance to a convex box is 1-Lipschitz: no point of a rod is
        # nearer than its centre's distance less half its length). When every rod is beyond
        # the distance clamp of every box, the bound is all anyone sees of the rod distances
        # (clamped node features, no live edge), so the 16-step search is skipped: usual
        # in the open, and the same result to the bit.
        half_length = 0.5 * contact.safe_norm(right - left).unsqueeze(-1)
        bound = point_distance[:, 6:] - half_length - rod_radius
        unseen = max(settings.distance_clamp, settings.contact_threshold)
        if bool((bound > unseen).all()):
            distances.append(torch.cat([cap_distance, bound], dim=1))
            normals.append(point_normal)
        else:
            nearest = contact.capsule_box_nearest_point(
                left.unsqueeze(2), right.unsqueeze(2), *box, iterations=CAPSULE_BOX_ITERATIONS
            )
            rod_distance, rod_normal = contact.sphere_box_distance_normal(nearest, rod_radius, *box)
            distances.append(torch.cat([cap_distance, rod_distance], dim=1))
            normals.append(torch.cat([point_normal[:, :6], rod_normal], dim=1))
    distance = torch.cat(distances, dim=-1) if len(distances) > 1 else distances[0]
    normal = torch.cat(normals, dim=-2) if len(normals) > 1 else normals[0]
    if surfaces.column_order is not None:
        distance = distance.index_select(-1, surfaces.column_order)
        normal = normal.index_select(-2, surfaces.column_order)
    order = surfaces.node_order  # grouped nodes back into the graph's node order
    distance = distance.index_select(1, order)
    normal = normal.index_select(1, order)
    node_velocity = velocities.unsqueeze(2)  # [B, 9, 1, 3]
    normal_speed = (node_velocity * normal).sum(-1, keepdim=True)
    tangential = node_velocity - normal_speed * normal
    clamped = distance.clamp(max=settings.contact_threshold).unsqueeze(-1)
    features = torch.cat([clamped, normal, normal_speed, tangential], dim=-1)
    return distance, features
