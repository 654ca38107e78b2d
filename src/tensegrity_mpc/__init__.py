"""tensegrity-mpc: model predictive control of tensegrity robots over a learned,
contact-aware graph neural network dynamics model."""

__version__ = "0.1.0"

from tensegrity_mpc.envs import register as _register_environments

_register_environments()  # gymnasium.make("tensegrity_mpc/Navigate-v0", course=...)
