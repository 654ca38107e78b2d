"""Controllers: the wavefront cost map (Algorithm 2), a generic MPPI, the navigation cost,
MPPI over any ``BatchedDynamics``, hybrid MPPI with turning primitives (Algorithm 1),
stall recovery and A* over primitives. Nothing here imports the model or the simulator:
they meet in ``tensegrity_mpc.experiments.controllers``."""
