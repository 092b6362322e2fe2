"""The Gymnasium ids of the package's environments, registered by entry-point string.

Run by ``import sgreward``: registering imports gymnasium only, never the environments'
modules (MuJoCo is imported when ``"sgreward/SensorAnt-v0"`` is made, not before).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__all__ = ["ANT_ENV_ID", "ENV_ID", "register_envs"]

#: The Gymnasium id of :class:`sgreward.envs.PathGridEnv`.
ENV_ID = "sgreward/PathGrid-v0"
#: The Gymnasium id of :class:`sgreward.envs.mujoco.SensorAntEnv` (``sgreward[mujoco]``).
ANT_ENV_ID = "sgreward/SensorAnt-v0"


def register_envs() -> None:
    """Register both ids once (a no-op when they are registered already)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="sgreward.envs.path_grid:PathGridEnv")
    if ANT_ENV_ID not in registry:
        register(
            id=ANT_ENV_ID, entry_point="sgreward.envs.mujoco:SensorAntEnv", max_episode_steps=1000
        )
