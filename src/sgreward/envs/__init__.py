"""Gymnasium environments for the experiment of section 4 of the paper.

:class:`PathGridEnv` is the 7x9 path-learning grid world with simulated vibration,
temperature and collision sensors (Eqs. 20-22) and the external reward of Eq. 29. ``import
sgreward`` registers it as ``"sgreward/PathGrid-v0"`` (:mod:`sgreward._envs_registration`)::

    import gymnasium
    import sgreward.envs

    env = gymnasium.make("sgreward/PathGrid-v0")

Maps are text files (format in :mod:`sgreward.envs.maps`); :func:`default_map` is the
reconstruction of the paper's Fig. 2.

``import sgreward`` also registers ``"sgreward/SensorAnt-v0"``, MuJoCo's Ant with its own sensors
(:mod:`sgreward.envs.mujoco`, optional extra ``sgreward[mujoco]``); MuJoCo is imported
only when that env is made.
"""

from __future__ import annotations

from sgreward._envs_registration import ANT_ENV_ID, ENV_ID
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
