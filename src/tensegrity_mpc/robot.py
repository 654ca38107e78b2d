"""Parameters of the three-bar tensegrity robot, in SI units, each with its source.

Every physical number the simulator uses lives here, once. The MJCF model is generated
from these values (``tensegrity_mpc.sim.mjcf``); nothing is hand-edited.

Topology (end-cap indices, rows ``2i`` and ``2i+1`` are the left and right ends of rod
``i``; the three left ends form one end triangle of the prism, the three right ends the
other):

- actuated short cables: the edges of the two end triangles,
  ``(0,2) (2,4) (4,0)`` on the left and ``(1,3) (3,5) (5,1)`` on the right;
- passive long tendons: each left end to the right end of the previous rod,
  ``(0,5) (2,1) (4,3)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

NUM_RODS = 3
NUM_END_CAPS = 6
NUM_ACTUATED_CABLES = 6
NUM_PASSIVE_TENDONS = 3

#: End-cap index pairs of the actuated cables (left triangle, then right triangle).
ACTUATED_CABLE_END_CAPS: tuple[tuple[int, int], ...] = (
    (0, 2),
    (2, 4),
    (4, 0),
    (1, 3),
    (3, 5),
    (5, 1),
)
#: End-cap index pairs of the passive tendons: left end of rod i to right end of rod i-1.
PASSIVE_TENDON_END_CAPS: tuple[tuple[int, int], ...] = ((0, 5), (2, 1), (4, 3))


def _parameter(default: float, unit: str, source: str) -> float:
    return field(default=default, metadata={"unit": unit, "source": source})


@dataclass(frozen=True)
class RobotParameters:
    """Physical parameters of the three-bar tensegrity (SI units).

    Sources: the paper (``shared/paper``), prior public work on the same robot
    (``shared/reference/prior-art-facts.md``), or ``estimate`` where neither gives a
    number and we chose a plausible value for the real hardware.
    """

    rod_length: float = _parameter(0.33, "m", "paper: three identical 33 cm rods")
    rod_radius: float = _parameter(0.008, "m", "estimate: 16 mm diameter rod tube")
    end_cap_radius: float = _parameter(0.0175, "m", "prior work: real robot end caps")
    rod_tube_mass: float = _parameter(0.08, "kg", "estimate: tube, wiring, battery share")
    motor_mass: float = _parameter(0.09, "kg", "estimate: geared DC motor, winch, housing")
    motor_offset: float = _parameter(
        0.07, "m", "estimate: motors sit this far from the rod centre, one each side"
    )
    motor_radius: float = _parameter(0.016, "m", "estimate: motor housing radius")
    end_cap_mass: float = _parameter(0.02, "kg", "estimate: 3D-printed cap with marker")
    # Prism shape: radius of the end triangles' circumcircle (rod length fixes the height).
    triangle_circumradius: float = _parameter(
        0.10, "m", "estimate: gives 17 cm short cables and ~20 cm resting height"
    )
    twist: float = _parameter(
        np.deg2rad(150.0), "rad", "equilibrium twist of a triangular tensegrity prism"
    )
    actuated_stiffness: float = _parameter(
        3000.0, "N/m", "estimate: braided line in series with a winch"
    )
    passive_stiffness: float = _parameter(
        400.0,
        "N/m",
        "estimate; measured here: with the pre-stretch below the shape holds within 1 % "
        "of design at rest (120 N/m sagged 3 %)",
    )
    actuated_pretension_strain: float = _parameter(
        0.02, "1", "estimate: rest length = design length * (1 - strain)"
    )
    passive_pretension_strain: float = _parameter(
        0.25, "1", "estimate: elastic tendons are pre-stretched by a quarter"
    )
    max_cable_force: float = _parameter(200.0, "N", "estimate: motor stall at the winch")
    min_rest_length: float = _parameter(0.09, "m", "estimate: winch fully wound")
    max_rest_length: float = _parameter(0.20, "m", "estimate: winch fully unwound")
    motor_max_speed: float = _parameter(
        0.8 * 23.04, "rad/s", "prior work: 0.8 x 23.04 rad/s, about 220 rpm at |u| = 1"
    )
    winch_radius: float = _parameter(0.0035, "m", "prior work: 3.5 mm winch")
    linear_damping: float = _parameter(
        0.4, "N s/m", "estimate: lumped structural and air damping per rod"
    )
    angular_damping: float = _parameter(
        0.002, "N m s/rad", "estimate: stops rods spinning about their own axis"
    )
    friction: float = _parameter(0.8, "1", "prior work: sliding friction on a floor")
    contact_stiffness: float = _parameter(
        1.0e5,
        "1/s^2",
        "measured here: MuJoCo direct solref stiffness; a 0.5 m drop sinks < 5 mm, "
        "2e5 goes unstable at the 2 ms physics step",
    )
    physics_timestep: float = _parameter(0.002, "s", "stability of the stiffest cable")
    control_period: float = _parameter(0.01, "s", "prior work: 100 Hz control and data")

    def __post_init__(self) -> None:
        steps = self.control_period / self.physics_timestep
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError("control_period must be a whole multiple of physics_timestep")
        if not 0 < self.min_rest_length < self.max_rest_length:
            raise ValueError("need 0 < min_rest_length < max_rest_length")

    # Derived quantities -----------------------------------------------------------------
    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.physics_timestep)

    @property
    def contact_damping(self) -> float:
        """Critical damping of the contact reference dynamics (1/s): 2 sqrt(stiffness)."""
        return 2.0 * float(np.sqrt(self.contact_stiffness))

    @property
    def max_cable_speed(self) -> float:
        """Largest rate of change of an actuated cable's rest length (m/s)."""
        return self.motor_max_speed * self.winch_radius

    @property
    def rod_mass(self) -> float:
        """Mass of one rod with its motors and end caps (kg)."""
        return self.rod_tube_mass + 2 * self.motor_mass + 2 * self.end_cap_mass

    def design_end_caps(self) -> np.ndarray:
        """End-cap positions of the unloaded prism, ``[6, 3]`` (m), prism axis along +z.

        Left ends (rows ``2i``) on the triangle at z = 0, right ends (rows ``2i+1``) on
        the triangle rotated by ``twist`` at the height that makes each rod
        ``rod_length`` long; centred on the origin.
        """
        radius = self.triangle_circumradius
        chord = 2.0 * radius * np.sin(self.twist / 2.0)
        if chord >= self.rod_length:
            raise ValueError("triangle_circumradius too large for the rod length")
        height = float(np.sqrt(self.rod_length**2 - chord**2))
        end_caps = np.zeros((NUM_END_CAPS, 3))
        for rod in range(NUM_RODS):
            angle = 2.0 * np.pi * rod / NUM_RODS
            end_caps[2 * rod] = [radius * np.cos(angle), radius * np.sin(angle), 0.0]
            end_caps[2 * rod + 1] = [
                radius * np.cos(angle + self.twist),
                radius * np.sin(angle + self.twist),
                height,
            ]
        return end_caps - end_caps.mean(axis=0)

    def design_cable_lengths(self) -> np.ndarray:
        """Lengths of the 6 actuated cables then the 3 tendons in the design pose, ``[9]`` (m)."""
        caps = self.design_end_caps()
        pairs = ACTUATED_CABLE_END_CAPS + PASSIVE_TENDON_END_CAPS
        return np.array([np.linalg.norm(caps[a] - caps[b]) for a, b in pairs])

    def initial_rest_lengths(self) -> np.ndarray:
        """Actuated cables' rest lengths at reset, ``[6]`` (m), within the motor limits."""
        lengths = self.design_cable_lengths()[:NUM_ACTUATED_CABLES]
        rest = lengths * (1.0 - self.actuated_pretension_strain)
        return np.clip(rest, self.min_rest_length, self.max_rest_length)

    def passive_rest_lengths(self) -> np.ndarray:
        """Passive tendons' rest lengths, ``[3]`` (m)."""
        lengths = self.design_cable_lengths()[NUM_ACTUATED_CABLES:]
        return lengths * (1.0 - self.passive_pretension_strain)

    def side_faces(self) -> list[tuple[int, int, int]]:
        """The six side faces of the prism: hull triangles with end caps from both ends.

        Sorted triples of end-cap indices. The robot rests on these; the two end triangles
        (all left or all right ends) are not rolling poses.
        """
        hull = ConvexHull(self.design_end_caps())
        faces = {tuple(sorted(int(i) for i in simplex)) for simplex in hull.simplices}
        return sorted(face for face in faces if len({i % 2 for i in face}) == 2)

    def as_table(self) -> list[tuple[str, float, str, str]]:
        """``(name, value, unit, source)`` for every parameter, for docs and notes."""
        return [
            (f.name, getattr(self, f.name), f.metadata["unit"], f.metadata["source"])
            for f in dataclasses.fields(self)
        ]
