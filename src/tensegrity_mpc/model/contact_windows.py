"""Which training windows hold contact with a wall or a ceiling, and the sampling weights
that give those windows their due in training.

Most of the data is open ground, yet the windows against a wall or under a ceiling are
the ones that decide whether a planner gets through a passage or under a block.
``TrainConfig.contact_weight`` draws a window in such contact that many times as often
as another one.

A window at sample ``t`` (``data.windows``) covers observations ``t .. t + steps``; it
is *in contact* when at any of them an end cap (a sphere of the end-cap radius) or a rod
(a capsule of the rod radius) comes within ``margin`` of a wall or ceiling box of its
course. Computed from the observed end caps and the course's geometry (what the data
holds), never MuJoCo's state. Neither the ground (plane, ramps, floors, terrain: always
touched) nor rod-rod contact counts: the rods of this robot come within 1 cm of one
another in 46 % of the observations of a primitive episode on open ground and touch in 16 %
(measured on ``flat``, 60 s; median distance 1.0 cm), so weighting it would weight nearly
every window (92 % of the 2 s windows of the primitive data).
"""

from __future__ import annotations

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.model import contact
from tensegrity_mpc.model.environment import KINDS, environment_tensors
from tensegrity_mpc.model.graph import CAPSULE_BOX_ITERATIONS

OBSTACLE_KINDS = ("wall", "ceiling")  # the box kinds whose touch makes a window "in contact"
CHUNK = 8192  # observations per batched distance evaluation (bounds the memory)


def obstacle_contact_steps(
    end_caps: np.ndarray,
    course: Course,
    rod_radius: float,
    end_cap_radius: float,
    margin: float,
) -> np.ndarray:
    """Per observation ``[T]`` (bool): is the robot with end caps ``end_caps`` ``[T, 6, 3]``
    (m) within ``margin`` (m) of one of ``course``'s walls or ceilings?"""
    caps = torch.as_tensor(np.asarray(end_caps), dtype=torch.float64)
    flags = np.zeros(caps.shape[0], dtype=bool)
    environment = environment_tensors(course)
    obstacle_rows = [
        row
        for row in range(environment.count)
        if KINDS[int(environment.kinds[row])] in OBSTACLE_KINDS and bool(environment.mask[row])
    ]
    for start in range(0, caps.shape[0], CHUNK):
        part = caps[start : start + CHUNK]  # [N, 6, 3]
        touched = torch.zeros(part.shape[0], dtype=torch.bool)
        for row in obstacle_rows:
            touched |= _box_contact(
                part,
                environment.centers[row],
                environment.rotations[row],
                environment.half_sizes[row],
                rod_radius,
                end_cap_radius,
                margin,
            )
        flags[start : start + CHUNK] = touched.numpy()
    return flags


def _box_contact(
    caps: torch.Tensor,
    center: torch.Tensor,
    rotation: torch.Tensor,
    half_size: torch.Tensor,
    rod_radius: float,
    end_cap_radius: float,
    margin: float,
) -> torch.Tensor:
    """``[N]``: an end cap or a rod of ``caps`` ``[N, 6, 3]`` within ``margin`` of one box."""
    count = caps.shape[0]
    spheres, _ = contact.sphere_box_distance_normal(
        caps, end_cap_radius, center, rotation, half_size
    )
    touched = (spheres < margin).any(dim=1)
    # A rod's distance to a convex box is at least its middle's less half its length
    # (1-Lipschitz), so the axis search runs only for rods that bound cannot rule out.
    left, right = caps[:, 0::2], caps[:, 1::2]  # [N, 3, 3]
    middle = 0.5 * (left + right)
    half_length = 0.5 * torch.linalg.vector_norm(right - left, dim=-1)
    middle_distance, _ = contact.sphere_box_distance_normal(
        middle, 0.0, center, rotation, half_size
    )
    candidates = (middle_distance - half_length - rod_radius < margin) & ~touched.unsqueeze(1)
    if candidates.any():
        sample, rod = torch.nonzero(candidates, as_tuple=True)
        radius = torch.full((len(sample),), rod_radius, dtype=caps.dtype)
        found = contact.capsule_box(
            left[sample, rod],
            right[sample, rod],
            radius,
            center.expand(len(sample), 3),
            rotation.expand(len(sample), 3, 3),
            half_size.expand(len(sample), 3),
            iterations=CAPSULE_BOX_ITERATIONS,
        )
        rods = torch.zeros(count, dtype=torch.bool)
        rods[sample[found.distance < margin]] = True
        touched |= rods
    return touched


def windows_in_contact(flags: list[np.ndarray], index: np.ndarray, steps: int) -> np.ndarray:
    """``[N]`` bool: window ``(episode, t)`` of ``index`` ``[N, 2]`` covers an observation
    ``t .. t + steps`` with ``flags[episode]`` set (``flags``: per episode, ``[T + 1]``)."""
    index = np.asarray(index, dtype=int)
    out = np.zeros(len(index), dtype=bool)
    # The rows of each episode, by one stable sort (not one scan of all rows per episode:
    # thousands of short episodes, e.g. collect-candidates', made that quadratic).
    order = np.argsort(index[:, 0], kind="stable")
    episodes, firsts = np.unique(index[order, 0], return_index=True)
    for episode, rows in zip(episodes, np.split(order, firsts[1:]), strict=True):
        # Prefix sums: the count of flagged observations in [t, t + steps] in O(1).
        counts = np.concatenate([[0], np.cumsum(flags[int(episode)].astype(np.int64))])
        starts = index[rows, 1]
        ends = np.minimum(starts + steps + 1, len(counts) - 1)
        out[rows] = counts[ends] - counts[starts] > 0
    return out


def sampling_probabilities(
    in_contact: np.ndarray,
    weight: float,
    datasets: np.ndarray | None = None,
    shares: tuple[float, ...] | None = None,
) -> np.ndarray:
    """Probabilities ``[N]`` of drawing each window: ``weight`` for one in contact, 1 for
    the others, normalised; with ``shares`` (one per dataset folder) and ``datasets``
    ``[N]`` (each window's folder), normalised within each folder first, so that folder
    ``d``'s windows together are drawn with probability ``shares[d] / sum(shares)`` (the
    shares of folders without a window of this length go to the others)."""
    weights = np.where(in_contact, float(weight), 1.0)
    if shares is not None:
        if datasets is None:
            raise ValueError("shares need each window's dataset")
        for number, share in enumerate(shares):
            rows = datasets == number
            total = weights[rows].sum()
            if total > 0:
                weights[rows] *= share / total
    return weights / weights.sum()
