"""A physics robot that rewards itself: PPO on the SensorAnt with and without SGR.

Three rewards, each trained with Stable-Baselines3 PPO over several seeds:

* ``ant``: Ant-v5's own reward: forward speed - control cost - contact cost + a
  ``healthy_reward`` of 1 per step, the episode ending when the torso leaves
  ``0.2 <= z <= 1``;
* ``sgr``: Ant-v5's reward without its hand-written ``healthy_reward``, termination and
  ``contact_cost`` (forward speed - control cost), plus SGR's ``M*`` from the Ant's own
  sensors (Eq. 31 with ``r_EX`` the stripped reward), with ``configs/ant.toml``
  (calibrated from a log of normal walking, ``make ant-config``);
* ``bare``: the same stripped reward without SGR (what SGR has to add to).

Every episode's return (of the reward trained on), mean forward speed and the share of
its steps on which the torso touches the ground (a fall or flip: Ant-v5 counts a flipped
Ant at z = 0.27 as healthy) go to ``curves.csv``; ``ant_sgr.png`` plots them against
training steps (mean and range over seeds), ``summary.json`` holds the last 20% of
training per reward and seed, and ``episode.gif`` shows the last SGR policy if MuJoCo can
render offscreen (EGL or OSMesa). SB3's own logs, with SGR's ``sgr/M_E/<sensor>`` and
``sgr/active/<sensor>`` per rollout (:class:`sgreward.sb3.SGRLoggerCallback`), go to
``logs/<reward>-<seed>/progress.csv``; each SGR run's policy and generator state are
saved under ``models/``.

Run ``make demo-ant`` (3 seeds x 200k steps, about 30 min on 2 cores) or e.g.
``python examples/ant_sgr.py --timesteps 20000 --seeds 1`` for a quick look.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

REWARDS = ("ant", "sgr", "bare")
ROOT = Path(__file__).resolve().parent.parent
STRIPPED = {"healthy_reward": 0.0, "terminate_when_unhealthy": False, "contact_cost_weight": 0.0}


class EpisodeStats(gym.Wrapper[Any, Any, Any, Any]):
    """Puts the episode's mean forward speed and torso-contact share in the last info."""

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        self._speed: list[float] = []
        self._touch: list[bool] = []

    def reset(self, **kwargs: Any) -> Any:
        self._speed, self._touch = [], []
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._speed.append(float(info["x_velocity"]))
        self._touch.append(bool(np.max(info["sensors"][:, 2]) > 0.0))
        if terminated or truncated:
            info["ant_episode"] = {
                "forward_speed": float(np.mean(self._speed)),
                "torso_contact": float(np.mean(self._touch)),
                "length": len(self._speed),
            }
        return obs, reward, terminated, truncated, info


def make_env(reward: str, config: Path, seed: int) -> gym.Env[Any, Any]:
    import sgreward.envs  # noqa: F401  (registers sgreward/SensorAnt-v0)
    from sgreward import RewardGenerator, load_config
    from sgreward.gym import SGRReward

    env: gym.Env[Any, Any] = gym.make(
        "sgreward/SensorAnt-v0", **({} if reward == "ant" else STRIPPED)
    )
    env = EpisodeStats(env)
    if reward == "sgr":
        env = SGRReward(env, RewardGenerator.from_config(load_config(config)))
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def train(reward: str, seed: int, timesteps: int, config: Path, out: Path) -> list[dict[str, Any]]:
    """One PPO run; returns one row per finished episode."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.logger import configure

    from sgreward.sb3 import SGRLoggerCallback

    torch.set_num_threads(1)
    rows: list[dict[str, Any]] = []

    class Episodes(BaseCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info and "ant_episode" in info:
                    rows.append(
                        {
                            "reward": reward,
                            "seed": seed,
                            "timestep": self.num_timesteps,
                            "return": float(info["episode"]["r"]),
                            **info["ant_episode"],
                        }
                    )
            return True

    env = make_env(reward, config, seed)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    model.set_logger(configure(str(out / "logs" / f"{reward}-{seed}"), ["csv"]))
    callbacks: list[BaseCallback] = [Episodes()]
    if reward == "sgr":
        callbacks.append(SGRLoggerCallback())
    start = time.perf_counter()
    model.learn(timesteps, callback=CallbackList(callbacks))
    seconds = time.perf_counter() - start
    for row in rows:
        row["steps_per_s"] = round(timesteps / seconds, 1)
    (out / "models").mkdir(parents=True, exist_ok=True)
    model.save(out / "models" / f"{reward}-{seed}")
    if reward == "sgr":
        sgr_env = env
        while not hasattr(sgr_env, "generator"):
            sgr_env = sgr_env.env  # type: ignore[attr-defined]
        sgr_env.generator.save(out / "models" / f"{reward}-{seed}-generator.npz")
    return rows


def _band(rows: list[dict[str, Any]], key: str, edges: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per seed, the mean of ``key`` over episodes ending in each bin; then over seeds."""
    seeds = sorted({r["seed"] for r in rows})
    per_seed = np.full((len(seeds), len(edges) - 1), np.nan)
    for i, seed in enumerate(seeds):
        mine = [r for r in rows if r["seed"] == seed]
        t = np.array([r["timestep"] for r in mine])
        v = np.array([r[key] for r in mine])
        for b in range(len(edges) - 1):
            sel = (t > edges[b]) & (t <= edges[b + 1])
            if sel.any():
                per_seed[i, b] = v[sel].mean()
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(per_seed, 0), np.nanmin(per_seed, 0), np.nanmax(per_seed, 0)


def plot(rows: list[dict[str, Any]], timesteps: int, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    edges = np.linspace(0, timesteps, 21)
    mid = (edges[1:] + edges[:-1]) / 2
    fig = Figure(figsize=(13, 3.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    keys = (("return", "episode return (own reward)"), ("forward_speed", "forward speed, m/s"),
            ("torso_contact", "share of steps with torso on the ground"))  # fmt: skip
    for reward in REWARDS:
        mine = [r for r in rows if r["reward"] == reward]
        if not mine:
            continue
        for ax, (key, label) in zip(axes, keys, strict=True):
            mean, lo, hi = _band(mine, key, edges)
            (line,) = ax.plot(mid, mean, label=reward)
            ax.fill_between(mid, lo, hi, color=line.get_color(), alpha=0.2)
            ax.set_ylabel(label)
    for ax in axes:
        ax.set_xlabel("training steps")
        ax.grid(alpha=0.3)
    axes[0].legend()
    n = len({r["seed"] for r in rows})
    fig.suptitle(f"PPO on SensorAnt-v0: mean and range over {n} seeds")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=100)


def summarize(rows: list[dict[str, Any]], timesteps: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for reward in REWARDS:
        per_seed = {}
        for seed in sorted({r["seed"] for r in rows if r["reward"] == reward}):
            late = [r for r in rows if r["reward"] == reward and r["seed"] == seed
                    and r["timestep"] > 0.8 * timesteps]  # fmt: skip
            if late:
                per_seed[seed] = {
                    k: round(float(np.mean([r[k] for r in late])), 4)
                    for k in ("return", "forward_speed", "torso_contact", "length")
                }
                per_seed[seed]["steps_per_s"] = late[0]["steps_per_s"]
        if per_seed:
            out[reward] = {
                "per_seed": per_seed,
                "mean": {
                    k: round(float(np.mean([s[k] for s in per_seed.values()])), 4)
                    for k in ("return", "forward_speed", "torso_contact", "length", "steps_per_s")
                },
            }
    return out


def record_gif(reward: str, seed: int, config: Path, out: Path, steps: int = 300) -> str:
    """An episode of a saved policy as a GIF; returns what happened (for the log)."""
    try:
        from PIL import Image
        from stable_baselines3 import PPO

        import sgreward.envs  # noqa: F401

        env = gym.make("sgreward/SensorAnt-v0", render_mode="rgb_array", width=320, height=240,
                       **({} if reward == "ant" else STRIPPED))  # fmt: skip
        model = PPO.load(out / "models" / f"{reward}-{seed}", device="cpu")
        obs, _ = env.reset(seed=seed)
        frames = []
        for step in range(steps):
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            if step % 2 == 0:
                frames.append(Image.fromarray(env.render()))
            if terminated or truncated:
                break
        env.close()
        frames[0].save(
            out / "episode.gif", save_all=True, append_images=frames[1:], duration=100, loop=0
        )
        return f"wrote {out / 'episode.gif'} ({len(frames)} frames, {reward} seed {seed})"
    except Exception as exc:  # no offscreen renderer here: the GIF is optional
        return f"no episode.gif: cannot render offscreen ({type(exc).__name__}: {exc})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=int, default=200_000, help="PPO steps per run")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rewards", nargs="+", default=list(REWARDS), choices=REWARDS)
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (one core each)")
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "ant.toml")
    parser.add_argument("--out", type=Path, default=Path("results/ant"))
    parser.add_argument("--no-gif", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, before MuJoCo loads
    from joblib import Parallel, delayed
    from tqdm import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    runs = [(r, s) for s in range(args.seeds) for r in args.rewards]
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    jobs = Parallel(n_jobs=args.jobs, return_as="generator_unordered")(
        delayed(train)(r, s, args.timesteps, args.config, args.out) for r, s in runs
    )
    for run_rows in tqdm(jobs, total=len(runs), desc="PPO runs", unit="run"):
        rows.extend(run_rows)
    rows.sort(key=lambda r: (REWARDS.index(r["reward"]), r["seed"], r["timestep"]))
    with open(args.out / "curves.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "wall_time_min": round((time.perf_counter() - start) / 60, 1),
        "last_20_percent": summarize(rows, args.timesteps),
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    plot(rows, args.timesteps, args.out / "ant_sgr.png")
    print(json.dumps(summary["last_20_percent"], indent=1))
    if not args.no_gif and "sgr" in args.rewards:
        print(record_gif("sgr", 0, args.config, args.out))
    minutes = summary["wall_time_min"]
    print(f"wrote {args.out}/ (curves.csv, summary.json, ant_sgr.png) in {minutes} min")


if __name__ == "__main__":
    main()
