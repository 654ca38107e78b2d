"""The paper's model errors over a rollout horizon.

``e_pos``: squared error of the robot's CoM, divided by the rod length (m^2 / m = m);
``e_rot``: angle between the true and predicted rod principal axes (rad), mean over rods.
Both are returned per horizon step ``[T]``, averaged over the batch.
"""

from __future__ import annotations

import torch

from tensegrity_mpc.control.body import heading_vectors


def center_of_mass(end_caps: torch.Tensor) -> torch.Tensor:
    """``[..., 6, 3]`` -> ``[..., 3]``: the mean of the rod centres (= of the end caps)."""
    return end_caps.mean(dim=-2)


def rod_axes(end_caps: torch.Tensor) -> torch.Tensor:
    """``[..., 6, 3]`` -> unit axes ``[..., 3, 3]``, left to right."""
    axis = end_caps[..., 1::2, :] - end_caps[..., 0::2, :]
    return axis / torch.sqrt((axis * axis).sum(-1, keepdim=True) + 1e-18)


def turn_error(predicted: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """``sin^2`` of the angle about z between the predicted and the true headings
    (``control.body.heading_vectors``, the cost's own), ``[...]`` for end caps
    ``[..., 6, 3]``: about the squared heading error (rad^2) when it is small, and the same
    for a heading and its reverse (the rolling axis is a line, so its sign is arbitrary)."""
    first, second = heading_vectors(predicted), heading_vectors(truth)
    return (first[..., 0] * second[..., 1] - first[..., 1] * second[..., 0]) ** 2


def horizon_errors(
    predicted: torch.Tensor, truth: torch.Tensor, rod_length: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``e_pos`` ``[T]`` (m) and ``e_rot`` ``[T]`` (rad) from end caps ``[B, T, 6, 3]``."""
    squared = ((center_of_mass(predicted) - center_of_mass(truth)) ** 2).sum(-1)  # [B, T]
    e_pos = squared.mean(0) / rod_length
    cosine = (rod_axes(predicted) * rod_axes(truth)).sum(-1).clamp(-1.0, 1.0)
    e_rot = torch.arccos(cosine).mean(dim=(0, 2))
    return e_pos, e_rot
