"""The prism's symmetry: one gait serves every resting face and every rod labelling.

The twisted three-bar prism has the symmetry group D3 (six rigid motions): turning by
120 degrees about its axis (rod i becomes rod i+1, ends kept), and half-turns about axes
across it (left and right ends swap, rod order reverses). These map cables to cables,
tendons to tendons, and act simply transitively on the six side faces: for every face
there is exactly one symmetry taking the canonical face onto it. A gait written for the
canonical face runs on any face by sending each canonical cable's target to the cable
the symmetry maps it to.

A half-turn reverses the labelled principal axis (left to right), hence the heading: what
rolls forward on the canonical face rolls backward in the new labelling. Turns keep their
sense (a rigid motion does not mirror), so cw stays cw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tensegrity_mpc.robot import ACTUATED_CABLE_END_CAPS, NUM_RODS


@dataclass(frozen=True)
class Symmetry:
    """One of the six symmetries, as a permutation of end caps and of actuated cables."""

    end_cap_map: tuple[int, ...]  # end cap a goes to end_cap_map[a]
    cable_map: tuple[int, ...]  # actuated cable c goes to cable_map[c]
    swaps_ends: bool  # a half-turn: left and right ends exchanged


def _cable_index(a: int, b: int) -> int:
    for index, pair in enumerate(ACTUATED_CABLE_END_CAPS):
        if {a, b} == set(pair):
            return index
    raise ValueError(f"no actuated cable between end caps {a} and {b}")


def _make(turns: int, swap: bool) -> Symmetry:
    end_cap_map = []
    for cap in range(2 * NUM_RODS):
        rod, is_right = divmod(cap, 2)
        if swap:  # rod i -> rod -i, left <-> right
            rod, is_right = (-rod) % NUM_RODS, 1 - is_right
        rod = (rod + turns) % NUM_RODS
        end_cap_map.append(2 * rod + is_right)
    cable_map = tuple(
        _cable_index(end_cap_map[a], end_cap_map[b]) for a, b in ACTUATED_CABLE_END_CAPS
    )
    return Symmetry(tuple(end_cap_map), cable_map, swap)


#: All six symmetries of the prism.
SYMMETRIES: tuple[Symmetry, ...] = tuple(_make(t, s) for s in (False, True) for t in range(3))


def symmetry_onto(canonical_face: tuple[int, int, int], face: tuple[int, int, int]) -> Symmetry:
    """The unique symmetry that maps ``canonical_face`` onto ``face`` (as sets)."""
    matches = [g for g in SYMMETRIES if {g.end_cap_map[a] for a in canonical_face} == set(face)]
    if len(matches) != 1:
        raise ValueError(f"{face} is not a side face of the prism")
    return matches[0]


def ground_face(end_caps: np.ndarray, faces: list[tuple[int, int, int]]) -> tuple[int, int, int]:
    """The side face the robot rests on: the one whose end caps are lowest on average.

    ``end_caps`` ``[6, 3]`` (m). Taking the lowest face rather than the three lowest caps
    stays meaningful mid-roll and on gentle slopes.
    """
    heights = np.asarray(end_caps)[:, 2]
    return min(faces, key=lambda face: float(heights[list(face)].sum()))
