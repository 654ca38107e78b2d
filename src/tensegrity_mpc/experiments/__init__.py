"""Experiments: one navigation episode, grids of episodes, the iteration loop."""
