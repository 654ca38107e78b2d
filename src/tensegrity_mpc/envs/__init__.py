"""Gymnasium environments. ``tensegrity_mpc/Navigate-v0`` (``envs.navigate.NavigateEnv``)
is registered when ``tensegrity_mpc`` is imported; the environment's module (MuJoCo, the
cost map) loads only when one is made."""

from __future__ import annotations

ENV_ID = "tensegrity_mpc/Navigate-v0"


def register() -> None:
    """Register ``ENV_ID`` with Gymnasium (once; nothing when Gymnasium is missing)."""
    try:
        import gymnasium
    except ImportError:  # a core dependency, but an API user may have stripped it
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="tensegrity_mpc.envs.navigate:NavigateEnv")
