"""Differentiable contact detection in PyTorch: signed distances, normals, closest points.

Every function is batched over leading dimensions (broadcasting) and returns a
``Contact`` whose ``distance`` is signed (negative when penetrating), ``normal`` the unit
vector from the second object towards the first (the direction that separates them),
``point_a`` the closest point on the first object and ``point_b`` on the second. Shapes:
inputs ``[..., 3]`` (points), ``[...]`` (radii), ``[..., 3, 3]`` (rotations, world from
box) and ``[..., 3]`` (box half sizes); outputs ``[...]`` and ``[..., 3]``.

Gradients are finite everywhere, including the degenerate cases (a sphere centre on a box
surface or inside it, parallel or crossing segments): norms are taken as
``sqrt(x . x + eps)`` and divisions are guarded.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

_EPS = 1e-18  # inside square roots: keeps gradients finite at zero length
_PARALLEL = 1e-10  # squared-sine threshold below which two segments count as parallel
_AXES = torch.arange(3)


class Contact(NamedTuple):
    distance: torch.Tensor  # [...] m, signed
    normal: torch.Tensor  # [..., 3] unit, from the second object towards the first
    point_a: torch.Tensor  # [..., 3] closest point on the first object
    point_b: torch.Tensor  # [..., 3] closest point on the second object


def safe_norm(vector: torch.Tensor, dim: int = -1, keepdim: bool = False) -> torch.Tensor:
    """Euclidean norm with a finite gradient at zero."""
    return torch.sqrt((vector * vector).sum(dim=dim, keepdim=keepdim) + _EPS)


def _unit(vector: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """``vector`` normalised, or ``fallback`` (unit) where it is (nearly) zero."""
    length = safe_norm(vector, keepdim=True)
    small = length < 1e-9
    return torch.where(small, fallback, vector / length.masked_fill(small, 1.0))


def sphere_plane(
    center: torch.Tensor,
    radius: torch.Tensor,
    plane_normal: torch.Tensor,
    plane_offset: torch.Tensor,
) -> Contact:
    """Sphere against the half-space ``n . x <= offset`` (``n`` unit, pointing out of it)."""
    center, plane_normal = torch.broadcast_tensors(center, plane_normal)
    height = (center * plane_normal).sum(-1) - plane_offset
    distance = height - radius
    point_b = center - height.unsqueeze(-1) * plane_normal
    point_a = center - radius.unsqueeze(-1) * plane_normal
    return Contact(distance, plane_normal, point_a, point_b)


def sphere_box(
    center: torch.Tensor,
    radius: torch.Tensor,
    box_center: torch.Tensor,
    box_rotation: torch.Tensor,
    box_half_size: torch.Tensor,
) -> Contact:
    """Sphere against an oriented box."""
    box_distance, normal, surface_local = _sphere_box_core(
        center, box_center, box_rotation, box_half_size
    )
    point_b = box_center + torch.einsum("...ij,...j->...i", box_rotation, surface_local)
    point_a = center - radius.unsqueeze(-1) * normal
    return Contact(box_distance - radius, normal, point_a, point_b)


def sphere_box_distance_normal(
    center: torch.Tensor,
    radius: float,
    box_center: torch.Tensor,
    box_rotation: torch.Tensor,
    box_half_size: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``sphere_box``'s signed distance and normal alone (what contact features use), for
    one radius: the same values, without the closest points."""
    box_distance, normal, _ = _sphere_box_core(center, box_center, box_rotation, box_half_size)
    return box_distance - radius, normal


def _sphere_box_core(
    center: torch.Tensor,
    box_center: torch.Tensor,
    box_rotation: torch.Tensor,
    box_half_size: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Distance of ``center`` to the box (signed), the world normal and the box-frame
    surface point."""
    local = torch.einsum("...ji,...j->...i", box_rotation, center - box_center)
    local, half = torch.broadcast_tensors(local, box_half_size)
    excess = local.abs() - half  # > 0 outside along an axis
    outside = torch.clamp(excess, min=0.0)
    outside_length = safe_norm(outside)
    largest, axis = excess.max(dim=-1)
    inside = largest <= 0.0
    # Outside: the box surface point is the clamped centre; the normal points to the centre.
    clamped = torch.maximum(torch.minimum(local, half), -half)
    sign = (local >= 0.0).to(local.dtype) * 2.0 - 1.0  # +1 where local >= 0 (and at -0), else -1
    # One-hot of the axis by comparison (the same values as ``one_hot``, without its checks).
    axis_one_hot = (axis.unsqueeze(-1) == _AXES.to(axis.device)).to(local.dtype)
    face_normal = axis_one_hot * sign
    outward_normal = _unit(local - clamped, face_normal)
    # Inside: the nearest face is along the axis of largest excess.
    face_point = torch.where(axis_one_hot.bool(), sign * half, local)
    normal_local = torch.where(inside.unsqueeze(-1), face_normal, outward_normal)
    surface_local = torch.where(inside.unsqueeze(-1), face_point, clamped)
    box_distance = torch.where(inside, largest, outside_length)
    normal = torch.einsum("...ij,...j->...i", box_rotation, normal_local)
    return box_distance, normal, surface_local


def closest_points_on_segments(
    a0: torch.Tensor, a1: torch.Tensor, b0: torch.Tensor, b1: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Parameters ``s, t`` in [0, 1] of the closest points of two segments.

    The points are ``a0 + s (a1 - a0)`` and ``b0 + t (b1 - b0)``.

    Parallel segments: the point of ``b`` closest to ``a0`` (clamped), then back onto
    ``a`` (one of the equally close pairs).
    """
    a0, a1, b0, b1 = torch.broadcast_tensors(a0, a1, b0, b1)
    da, db, r = a1 - a0, b1 - b0, a0 - b0
    aa = (da * da).sum(-1).clamp_min(1e-18)
    bb = (db * db).sum(-1).clamp_min(1e-18)
    ab = (da * db).sum(-1)
    ar = (da * r).sum(-1)
    br = (db * r).sum(-1)
    denominator = aa * bb - ab * ab
    parallel = denominator <= _PARALLEL * aa * bb
    safe_denominator = torch.where(parallel, torch.ones_like(denominator), denominator)
    s = torch.where(parallel, torch.zeros_like(ar), ((ab * br - bb * ar) / safe_denominator))
    s = s.clamp(0.0, 1.0)
    t = ((ab * s + br) / bb).clamp(0.0, 1.0)
    s = ((ab * t - ar) / aa).clamp(0.0, 1.0)
    return s, t


def capsule_capsule(
    a0: torch.Tensor,
    a1: torch.Tensor,
    radius_a: torch.Tensor,
    b0: torch.Tensor,
    b1: torch.Tensor,
    radius_b: torch.Tensor,
) -> Contact:
    """Capsule (segment ``a0``-``a1``, radius ``radius_a``) against capsule ``b``."""
    s, t = closest_points_on_segments(a0, a1, b0, b1)
    on_a = a0 + s.unsqueeze(-1) * (a1 - a0)
    on_b = b0 + t.unsqueeze(-1) * (b1 - b0)
    gap = on_a - on_b
    # Crossing axes: separate along the common perpendicular (or any perpendicular).
    perpendicular = torch.cross(a1 - a0, b1 - b0, dim=-1)
    fallback_axis = torch.zeros_like(gap)
    fallback_axis[..., 2] = 1.0
    fallback = _unit(perpendicular, fallback_axis)
    normal = _unit(gap, fallback)
    distance = safe_norm(gap) - radius_a - radius_b
    return Contact(
        distance,
        normal,
        on_a - radius_a.unsqueeze(-1) * normal,
        on_b + radius_b.unsqueeze(-1) * normal,
    )


def capsule_plane(
    a0: torch.Tensor,
    a1: torch.Tensor,
    radius: torch.Tensor,
    plane_normal: torch.Tensor,
    plane_offset: torch.Tensor,
) -> Contact:
    """Capsule against the half-space ``n . x <= offset``: its lower end decides."""
    first = sphere_plane(a0, radius, plane_normal, plane_offset)
    second = sphere_plane(a1, radius, plane_normal, plane_offset)
    pick_first = first.distance <= second.distance
    return _select(pick_first, first, second)


def capsule_box(
    a0: torch.Tensor,
    a1: torch.Tensor,
    radius: torch.Tensor,
    box_center: torch.Tensor,
    box_rotation: torch.Tensor,
    box_half_size: torch.Tensor,
    iterations: int = 24,
) -> Contact:
    """Capsule against an oriented box, by minimising the sphere-box distance along the axis.

    The distance from a point moving along a segment to a convex box is convex in the
    segment parameter, so a fixed number of ternary-search steps finds its minimum (to
    ``(2/3)^iterations`` of the length); gradients flow through the final point only
    (the envelope theorem makes that the true gradient of the minimum).
    """
    point = capsule_box_nearest_point(a0, a1, box_center, box_rotation, box_half_size, iterations)
    return sphere_box(point, radius, box_center, box_rotation, box_half_size)


def capsule_box_nearest_point(
    a0: torch.Tensor,
    a1: torch.Tensor,
    box_center: torch.Tensor,
    box_rotation: torch.Tensor,
    box_half_size: torch.Tensor,
    iterations: int = 24,
) -> torch.Tensor:
    """The point of segment ``a0``-``a1`` nearest to the box ``[..., 3]`` (ternary search,
    see ``capsule_box``)."""
    # Search in the box's frame with a bare signed-distance function (no gradients).
    with torch.no_grad():
        start = torch.einsum("...ji,...j->...i", box_rotation, a0 - box_center)
        end = torch.einsum("...ji,...j->...i", box_rotation, a1 - box_center)
        start, end, half = torch.broadcast_tensors(start, end, box_half_size)
        span = end - start
        low = torch.zeros(start.shape[:-1], dtype=a0.dtype, device=a0.device)
        high = torch.ones_like(low)

        def box_distance(parameter: torch.Tensor) -> torch.Tensor:
            excess = (start + parameter.unsqueeze(-1) * span).abs() - half
            outside = torch.sqrt((excess.clamp(min=0.0) ** 2).sum(-1))
            return outside + excess.max(dim=-1).values.clamp(max=0.0)

        for _ in range(iterations):
            third = (high - low) / 3.0
            # Both trial points in one evaluation: half the operations, the same values.
            trial = torch.stack([low + third, high - third])
            distances = box_distance(trial)
            move_low = distances[0] > distances[1]
            low = torch.where(move_low, trial[0], low)
            high = torch.where(move_low, high, trial[1])
    s = 0.5 * (low + high)
    return a0 + s.unsqueeze(-1) * (a1 - a0)


def _select(condition: torch.Tensor, first: Contact, second: Contact) -> Contact:
    vector = condition.unsqueeze(-1)
    return Contact(
        torch.where(condition, first.distance, second.distance),
        torch.where(vector, first.normal, second.normal),
        torch.where(vector, first.point_a, second.point_a),
        torch.where(vector, first.point_b, second.point_b),
    )
