"""The robot in MuJoCo: MJCF generation, the simulator, rendering."""

from tensegrity_mpc.sim.simulator import Observation, ObservationNoise, RodState, TensegritySim

__all__ = ["Observation", "ObservationNoise", "RodState", "TensegritySim"]
