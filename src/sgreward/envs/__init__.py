"""Gymnasium environments for the experiment of section 4 of the paper.

:class:`PathGridEnv` is the 7x9 path-learning grid world with simulated vibration,
temperature and collision sensors (Eqs. 20-22) and the external reward of Eq. 29. Importing
this package registers it as ``"sgreward/PathGrid-v0"``::

    import gymnasium
    import sgreward.envs

    env = gymnasium.make("sgreward/PathGrid-v0")

Maps are text files (format in :mod:`sgreward.envs.maps`); :func:`default_map` is the
reconstruction of the paper's Fig. 2.

It also registers ``"sgreward/SensorAnt-v0"``, MuJoCo's Ant with its own sensors
(:mod:`sgreward.envs.mujoco`, optional extra ``sgreward[mujoco]``); MuJoCo is imported
only when that env is made.
"""

from __future__ import annotations

import gymnasium

from sgreward.envs.maps import (
    ACTION_NAMES,
    MAP_NAMES,
    GridMap,
    Position,
    branch_label,
    default_map,
    load_map,
    named_map,
    parse_branch_label,
    parse_map,
    parse_square,
    resolve_map,
    square_name,
)
from sgreward.envs.path_grid import SENSOR_NAMES, PathGridEnv, sensor_block

__all__ = [
    "ACTION_NAMES",
    "ANT_ENV_ID",
    "ENV_ID",
    "MAP_NAMES",
    "SENSOR_NAMES",
    "GridMap",
    "PathGridEnv",
    "Position",
    "branch_label",
    "default_map",
    "load_map",
    "named_map",
    "parse_branch_label",
    "parse_map",
    "parse_square",
    "resolve_map",
    "sensor_block",
    "square_name",
]

ENV_ID = "sgreward/PathGrid-v0"
"""The Gymnasium id of :class:`PathGridEnv`."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="sgreward.envs.path_grid:PathGridEnv")

ANT_ENV_ID = "sgreward/SensorAnt-v0"
"""The Gymnasium id of :class:`sgreward.envs.mujoco.SensorAntEnv` (needs ``sgreward[mujoco]``)."""

if ANT_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ANT_ENV_ID, entry_point="sgreward.envs.mujoco:SensorAntEnv", max_episode_steps=1000
    )
