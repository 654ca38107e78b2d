"""The robot in MuJoCo: MJCF generation, the simulator, rendering, and the MuJoCo oracle
(``sim.oracle``)."""

from tensegrity_mpc.sim.simulator import (
    Observation,
    ObservationNoise,
    RodState,
    TensegritySim,
    resting_observations,
)

__all__ = ["Observation", "ObservationNoise", "RodState", "TensegritySim", "resting_observations"]
