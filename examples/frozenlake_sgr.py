"""SGR on Gymnasium's FrozenLake: learn to avoid the holes with no hand-made penalty.

FrozenLake's own reward is 1 at the goal and 0 everywhere else, holes included: falling
in just ends the episode. Here the agent carries one extra sensor, a *depth probe* that
reads the water depth under the square it steps on (high on a hole, a little higher next
to one, low on thick ice, with noise). :class:`sgreward.gym.reward.SGRReward` turns those
readings into ``M*`` (Eqs. 1-17) and the agent learns from ``r = r_env + M*`` (Eq. 31):
the only notion of "hole = bad" is what SGR generates from the probe. Nobody wrote a hole
penalty.

Tabular Q-learning (:class:`sgreward.agents.QLearningAgent`, Eq. 18) is trained once with
the SGR reward and once with the environment's reward alone, on the same seeds and
budget; each greedy policy is then evaluated on the deterministic 4x4 map.

Run ``python examples/frozenlake_sgr.py`` for the full comparison (a few seconds).
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from sgreward import PredictorSpec, RewardGenerator, SensorSpec
from sgreward.agents import QLearningAgent
from sgreward.gym import SGRReward

MAP = "4x4"
#: Depth readings (arbitrary units on [0, 1]): hole, ice next to a hole, thick ice.
DEPTH_HOLE, DEPTH_NEAR, DEPTH_ICE = 0.9, 0.25, 0.1
INPUTS_PER_STEP = 50


def make_env() -> gym.Env[Any, Any]:
    """The deterministic 4x4 FrozenLake (episodes truncated after 100 steps)."""
    return gym.make("FrozenLake-v1", map_name=MAP, is_slippery=False)


def depth_map(desc: NDArray[Any]) -> NDArray[np.float64]:
    """Mean depth reading of every square, derived from the map's letters."""
    holes = np.asarray(desc).astype(str) == "H"
    near = np.zeros_like(holes)
    near[1:] |= holes[:-1]
    near[:-1] |= holes[1:]
    near[:, 1:] |= holes[:, :-1]
    near[:, :-1] |= holes[:, 1:]
    depth = np.where(near, DEPTH_NEAR, DEPTH_ICE)
    return np.where(holes, DEPTH_HOLE, depth).ravel().astype(np.float64)


class DepthProbe:
    """The sensor: ``INPUTS_PER_STEP`` noisy depth readings of the square entered.

    Used as ``SGRReward(..., sensors=DepthProbe(...))``: called with ``(obs, info)`` after
    each step, it returns the step's block, shape ``(n_inputs, 1)``.
    """

    def __init__(self, desc: NDArray[Any], rng: np.random.Generator, noise: float = 0.05):
        self.depth = depth_map(desc)
        self.rng = rng
        self.noise = noise

    def __call__(self, obs: Any, info: dict[str, Any]) -> NDArray[np.float64]:
        level = self.depth[int(obs)]
        noisy = level + self.noise * self.rng.uniform(-1.0, 1.0, INPUTS_PER_STEP)
        return np.asarray(noisy, dtype=np.float64)[:, None]


def depth_generator() -> RewardGenerator:
    """SGR for the probe: range [0, 1], the paper's steepness and rates (Table 3).

    ``delta0 = 0.3``: the magnitude indicator (Eq. 1) flags a mean reading above
    ``(max + delta) / 2 = 0.65``. ``s = 2.0``: the predictability indicator (Eq. 4) only
    flags a jump of more than ``sqrt(s ln 2) = 1.18``, more than the range, so the jump
    back to the start square after a fall is not taken for danger: the probe warns by
    magnitude alone. A linear AR predictor keeps it fast.
    """
    spec = SensorSpec(
        "depth",
        min=0.0,
        max=1.0,
        n=0.08,
        delta0=0.3,
        beta=0.001,
        s=2.0,
        k=250.0,
        gamma_t=0.9,
        predictor=PredictorSpec(kind="linear", window=5, history=100),
    )
    return RewardGenerator([spec])


def train(
    use_sgr: bool,
    episodes: int,
    seed: int,
    alpha: float = 0.5,
    gamma: float = 0.95,
) -> QLearningAgent:
    """Q-learning (Eq. 18) with epsilon decaying linearly from 1 to 0.05 over training."""
    env_ss, agent_ss, probe_ss = np.random.SeedSequence(seed).spawn(3)
    env: gym.Env[Any, Any] = make_env()
    if use_sgr:
        probe = DepthProbe(env.unwrapped.desc, np.random.default_rng(probe_ss))  # type: ignore[attr-defined]
        env = SGRReward(env, depth_generator(), sensors=probe, mode="add")
    n_states = int(env.observation_space.n)  # type: ignore[attr-defined]
    n_actions = int(env.action_space.n)  # type: ignore[attr-defined]
    agent = QLearningAgent(n_states, n_actions, np.random.default_rng(agent_ss), alpha, gamma)
    state, _ = env.reset(seed=int(env_ss.generate_state(1)[0]))
    for episode in range(episodes):
        if episode:
            state, _ = env.reset()
        eps = max(0.05, 1.0 - episode / max(1, 0.8 * episodes))
        while True:
            action = agent.act(int(state), eps)
            nxt, reward, terminated, truncated, _ = env.step(action)
            agent.update(int(state), action, float(reward), int(nxt), terminated)
            state = nxt
            if terminated or truncated:
                break
    env.close()
    return agent


def greedy_success(agent: QLearningAgent, episodes: int) -> float:
    """Fraction of greedy episodes (ties broken at random) that reach the goal."""
    env = make_env()
    wins = 0
    for _ in range(episodes):
        state, _ = env.reset()
        while True:
            state, reward, terminated, truncated, _ = env.step(agent.greedy(int(state)))
            if terminated or truncated:
                wins += int(float(reward) > 0.0)
                break
    env.close()
    return wins / episodes


def run(
    episodes: int = 200, seed: int = 0, agents: int = 10, eval_episodes: int = 20
) -> dict[str, float]:
    """Train ``agents`` Q-learners per reward and compare their greedy success rates.

    Args:
        episodes: Training episodes per agent.
        seed: Root seed; agent ``k`` of both rewards uses the same derived seed.
        agents: Independent agents per reward.
        eval_episodes: Greedy evaluation episodes per agent.

    Returns:
        ``{"success_rate_sgr", "success_rate_env"}``: the fraction of all greedy
        evaluation episodes that reached the goal, with SGR (``r_env + M*``) and with the
        environment's reward alone.
    """
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(agents)]
    out: dict[str, float] = {}
    for key, use_sgr in (("success_rate_sgr", True), ("success_rate_env", False)):
        rates = [greedy_success(train(use_sgr, episodes, s), eval_episodes) for s in seeds]
        out[key] = float(np.mean(rates))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, nargs="+", default=[50, 100, 200, 500])
    parser.add_argument("--agents", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"FrozenLake {MAP}, non-slippery; greedy success over {args.agents} agents")
    print(f"{'episodes':>8}  {'SGR (r_env + M*)':>16}  {'env reward alone':>16}")
    for n in args.episodes:
        res = run(n, args.seed, args.agents)
        print(f"{n:>8}  {res['success_rate_sgr']:>16.0%}  {res['success_rate_env']:>16.0%}")


if __name__ == "__main__":
    main()
