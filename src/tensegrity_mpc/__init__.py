"""tensegrity-mpc: model predictive control of tensegrity robots over a learned,
contact-aware graph neural network dynamics model."""

__version__ = "0.1.0"
