"""Gymnasium wrappers that put SGR on any environment: one env, or a vector of them.

* :class:`SGRReward` (:mod:`sgreward.gym.reward`): ``r = r_env + M*`` per step;
* :class:`SGRVectorReward` (:mod:`sgreward.gym.vector`): the same for every sub-env of a
  :class:`gymnasium.vector.VectorEnv` in one call.
"""

from sgreward.gym.reward import REWARD_MODES, SGRReward, make_sgr_env, sgr_info
from sgreward.gym.vector import SGRVectorReward, batch_sgr_info

__all__ = [
    "REWARD_MODES",
    "SGRReward",
    "SGRVectorReward",
    "batch_sgr_info",
    "make_sgr_env",
    "sgr_info",
]
