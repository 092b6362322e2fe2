"""SGR on MuJoCo's Hopper-v5 from its own observation: calibrate, train PPO, checkpoint, resume.

1. Normal operation: the healthy steps of random rollouts, each step read as four sensors
   of the observation (height, |tilt|, the fastest joint's speed, |forward speed|).
2. ``sgreward.calibrate``: every sensor's constants from that log at a chosen false-alarm
   rate, one input per action (the linear predictor), each sensor's direction found from
   the log (a height that must not fall looks below).
3. PPO on a ``SubprocVecEnv`` of ``SGRReward(Hopper-v5)`` under ``VecNormalize``: the reward
   is Hopper's own plus ``w M*``; every worker builds its own generator from the config;
   ``SGRCheckpointCallback`` saves the generators beside each checkpoint.
4. Resume: the model, the normalisation and every worker's generator from the last
   checkpoint, then train on.

``python examples/hopper_sgr.py`` (defaults: 4,000 normal steps, 4 workers, 100,000 steps,
about 15 minutes on 2 cores); ``--steps 2000 --normal 500`` for a look in a minute.
Needs the extras ``sgreward[sb3,mujoco]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sgreward
from sgreward.gym import SGRReward

ENV_ID = "Hopper-v5"
SENSORS = ("height", "tilt", "joint_speed", "speed")


def hopper_sensors(obs: Any, info: dict[str, Any]) -> np.ndarray:
    """The step's sensor reading ``(4,)``: one input per step (module-level: picklable)."""
    return np.array([obs[0], abs(obs[1]), float(np.abs(obs[8:11]).max()), abs(obs[5])])


def normal_operation(steps: int, seed: int = 0) -> np.ndarray:
    """Sensor rows of ``steps`` healthy steps of random rollouts (the unhealthy ones left out)."""
    env = gym.make(ENV_ID)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows: list[np.ndarray] = []
    while len(rows) < steps:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3))
        if terminated:
            obs, _ = env.reset()
            continue
        rows.append(hopper_sensors(obs, {}))
        if truncated:
            obs, _ = env.reset()
    env.close()
    return np.array(rows)


def calibrated_config(steps: int, false_alarm: float) -> sgreward.SGRConfig:
    """Step 2: the SGR config of the Hopper's sensors, from :func:`normal_operation`."""
    log = normal_operation(steps)
    return sgreward.calibrate(
        log, list(SENSORS), false_alarm=false_alarm, inputs_per_action=1, directions="auto"
    )


def vec_env(config: sgreward.SGRConfig, n_envs: int, seed: int, weight: float) -> Any:
    """Step 3's environments: ``n_envs`` workers, each its own generator built from ``config``."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return make_vec_env(
        ENV_ID,
        n_envs=n_envs,
        seed=seed,
        wrapper_class=SGRReward,  # type: ignore[arg-type]  # generator: in wrapper_kwargs
        wrapper_kwargs={"generator": config, "sensors": hopper_sensors, "weight": weight},
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "fork"},  # workers inherit this module's functions
    )


def train(
    config: sgreward.SGRConfig,
    out: Path,
    steps: int,
    n_envs: int = 4,
    seed: int = 0,
    weight: float = 1.0,
    n_steps: int = 256,
) -> tuple[Any, Path]:
    """Step 3: PPO for ``steps`` steps; returns the model and the last checkpoint's stem."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from sgreward.sb3 import SGRCheckpointCallback, SGRLoggerCallback

    venv = VecNormalize(vec_env(config, n_envs, seed, weight))
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, seed=seed, device="cpu")
    every = max(steps // (2 * n_envs), 1)
    checkpoints = SGRCheckpointCallback(every, str(out), "ppo", save_vecnormalize=True)
    model.learn(steps, callback=[checkpoints, SGRLoggerCallback()])
    done = every * n_envs * (model.num_timesteps // (every * n_envs))
    venv.close()
    return model, out / f"ppo_{done}_steps"


def resume(
    config: sgreward.SGRConfig, stem: Path, steps: int, n_envs: int = 4, weight: float = 1.0
) -> Any:
    """Step 4: the model, ``VecNormalize`` and the generators of checkpoint ``stem``, trained on."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from sgreward.sb3 import load_generators

    steps_done = stem.name.split("_")[1]
    venv = VecNormalize.load(
        str(stem.parent / f"ppo_vecnormalize_{steps_done}_steps.pkl"),
        vec_env(config, n_envs, seed=1, weight=weight),
    )
    load_generators(venv, stem.parent / f"ppo_sgr_{steps_done}_steps")
    model = PPO.load(str(stem) + ".zip", env=venv, device="cpu")
    model.learn(steps, reset_num_timesteps=False)
    venv.close()
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--normal", type=int, default=4000, help="steps of normal operation")
    parser.add_argument("--false-alarm", type=float, default=1e-3, help="per action")
    parser.add_argument("--steps", type=int, default=100_000, help="PPO steps (then as many again)")
    parser.add_argument("--envs", type=int, default=4, help="SubprocVecEnv workers")
    parser.add_argument("--weight", type=float, default=1.0, help="w in r = r_env + w M*")
    parser.add_argument("--n-steps", type=int, default=256, help="PPO's rollout per worker")
    parser.add_argument("--out", type=Path, default=Path("results/hopper"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    config = calibrated_config(args.normal, args.false_alarm)
    (args.out / "hopper.toml").write_text(sgreward.dump_config(config))
    kinds = {s.name: (s.predictor.kind, s.direction) for s in config.sensors}
    print(f"calibrated from {args.normal} healthy steps: {kinds}")
    model, stem = train(
        config, args.out, args.steps, args.envs, weight=args.weight, n_steps=args.n_steps
    )
    print(f"trained {model.num_timesteps} steps; last checkpoint {stem}.zip")
    resumed = resume(config, stem, args.steps, args.envs, args.weight)
    print(f"resumed from {stem.name}: {resumed.num_timesteps} steps in all")


if __name__ == "__main__":
    main()
