"""A physics robot that rewards itself: PPO on the SensorAnt with and without SGR.

Three rewards, each trained with Stable-Baselines3 PPO (default hyperparameters, one core
per run) over several seeds at the same budget:

* ``ant-v5``: Ant-v5's own reward: forward speed - control cost - contact cost + a
  ``healthy_reward`` of 1 per step, the episode ending when the torso leaves
  ``0.2 <= z <= 1``;
* ``forward+sgr``: Ant-v5's reward without its hand-written ``healthy_reward``,
  termination and ``contact_cost`` (forward speed - control cost), plus SGR's ``M*`` from
  the Ant's own sensors (Eq. 31 with ``r_EX`` the stripped reward);
* ``forward``: the same stripped reward without SGR (what SGR has to add to).

SGR's config is calibrated from a working robot: the ``ant-v5`` policy of seed 0, trained
first, walks stochastically (as in training) on Ant-v5's env for ``--log-actions``
healthy actions (``walk.csv``); ``sgreward calibrate`` with ``configs/ant-base.toml``
writes ``ant.toml`` (``--stage config --config-out configs/ant.toml`` is ``make
ant-config``). Then the two other rewards train, and every final policy is evaluated on
``--eval-episodes`` episodes of the stripped env (no termination, 1000 steps; see
``ant_probe.py``). ``ant-demo.json`` holds per reward ``speed_mps``, ``fall_share``,
``flips``, ``length``, ``seeds``, ``steps`` (means over seeds, and per seed), SGR's
danger rates and the held-out danger table; ``ant_sgr.png`` the learning curves and SGR's
per-sensor ``M_E`` and active share during training (SB3's logs,
:class:`sgreward.sb3.SGRLoggerCallback`, in ``logs/<reward>-<seed>/progress.csv``).
Finished runs are kept under ``runs/`` and ``models/`` and not retrained on a rerun.

Run ``make demo-ant`` (3 seeds x 300k steps, about 40 min on 2 cores) or e.g.
``python examples/ant_sgr.py --timesteps 20000 --seeds 1`` for a quick look.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from ant_probe import STRIPPED, danger_table, evaluate, log_walk, pooled

REWARDS = ("ant-v5", "forward+sgr", "forward")
ROOT = Path(__file__).resolve().parent.parent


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
    import sgreward  # noqa: F401  (registers sgreward/SensorAnt-v0)
    from sgreward import RewardGenerator, load_config
    from sgreward.gym import SGRReward

    env: gym.Env[Any, Any] = gym.make(
        "sgreward/SensorAnt-v0", **({} if reward == "ant-v5" else STRIPPED)
    )
    env = EpisodeStats(env)
    if reward == "forward+sgr":
        env = SGRReward(env, RewardGenerator.from_config(load_config(config)))
    env = gym.wrappers.RecordEpisodeStatistics(env)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def train(reward: str, seed: int, timesteps: int, config: Path, out: Path) -> list[dict[str, Any]]:
    """One PPO run (or the saved one); returns one row per finished training episode."""
    tag = f"{reward}-{seed}"
    saved = out / "runs" / f"{tag}.json"
    if saved.exists() and (out / "models" / f"{tag}.zip").exists():
        kept: dict[str, Any] = json.loads(saved.read_text())
        if kept["timesteps"] == timesteps:
            return list(kept["rows"])
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.logger import configure

    from sgreward.sb3 import SGRLoggerCallback

    torch.set_num_threads(1)
    rows: list[dict[str, Any]] = []

    class Episodes(BaseCallback):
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
    model.set_logger(configure(str(out / "logs" / tag), ["csv"]))
    callbacks: list[BaseCallback] = [Episodes()]
    if reward == "forward+sgr":
        callbacks.append(SGRLoggerCallback())
    start = time.perf_counter()
    model.learn(timesteps, callback=CallbackList(callbacks))
    seconds = time.perf_counter() - start
    (out / "models").mkdir(parents=True, exist_ok=True)
    model.save(out / "models" / tag)
    saved.parent.mkdir(parents=True, exist_ok=True)
    record = {"timesteps": timesteps, "steps_per_s": round(timesteps / seconds, 1), "rows": rows}
    saved.write_text(json.dumps(record))
    return rows


def train_all(runs: list[tuple[str, int]], args: argparse.Namespace, config: Path) -> list[Any]:
    from joblib import Parallel, delayed
    from tqdm import tqdm

    rows: list[dict[str, Any]] = []
    jobs = Parallel(n_jobs=args.jobs, return_as="generator_unordered")(
        delayed(train)(r, s, args.timesteps, config, args.out) for r, s in runs
    )
    start = time.perf_counter()
    bar = tqdm(jobs, total=len(runs), desc="PPO runs", unit="run", disable=not sys.stderr.isatty())
    for done, run_rows in enumerate(bar, 1):
        rows.extend(run_rows)
        if not sys.stderr.isatty():
            print(
                f"PPO runs: {done}/{len(runs)} in {time.perf_counter() - start:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    return rows


def calibrate(args: argparse.Namespace) -> tuple[Path, dict[str, int]]:
    """Log the seed-0 ``ant-v5`` walker, calibrate; returns the config and the log's counts.

    A config already calibrated under ``--out`` is kept (the runs there trained on it).
    """
    config, record = args.out / "ant.toml", args.out / "calibration-log.json"
    if not (config.exists() and record.exists()):
        record.write_text(json.dumps(_calibrate_from_walker(args, config)) + "\n")
    counts = dict(json.loads(record.read_text()))
    if args.config_out is not None:
        shutil.copyfile(config, args.config_out)
        print(f"wrote {args.config_out} (calibrated from {counts})", file=sys.stderr)
    return config, counts


def _calibrate_from_walker(args: argparse.Namespace, config: Path) -> dict[str, int]:
    from stable_baselines3 import PPO

    walker = PPO.load(args.out / "models" / "ant-v5-0", device="cpu")
    walker.set_random_seed(1_000)  # its action noise
    counts = log_walk(walker, args.out / "walk.csv", args.log_actions, seed=1_000)
    command = [sys.executable, "-m", "sgreward", "calibrate", str(args.out / "walk.csv"),
               "--action-column", "action", "--config", str(ROOT / "configs" / "ant-base.toml"),
               "--range", "torso_touch=0:20", "--out", str(config),
               "--false-alarm", str(args.false_alarm),
               "--report", str(args.out / "calibration"), "--no-plot"]  # fmt: skip
    subprocess.run(command, check=True)
    return counts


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


def sgr_logs(out: Path, seeds: list[int]) -> dict[str, Any]:
    """Per sensor, SGR's ``M_E`` and active share per rollout of ``forward+sgr`` (SB3 logs)."""
    import csv

    per_seed = []
    for seed in seeds:
        path = out / "logs" / f"forward+sgr-{seed}" / "progress.csv"
        if path.exists():
            with open(path) as fh:
                per_seed.append(list(csv.DictReader(fh)))
    if not per_seed:
        return {}
    n = min(len(rows) for rows in per_seed)
    keys = [k for k in per_seed[0][0] if k.startswith(("sgr/M_E/", "sgr/active/"))]
    mean = {
        k: [float(np.mean([float(rows[i][k]) for rows in per_seed])) for i in range(n)]
        for k in keys
    }
    mean["time/total_timesteps"] = [float(per_seed[0][i]["time/total_timesteps"]) for i in range(n)]
    return mean


def plot(rows: list[dict[str, Any]], logs: dict[str, Any], timesteps: int, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from sgreward.envs.mujoco import SENSOR_NAMES

    edges = np.linspace(0, timesteps, 21)
    mid = (edges[1:] + edges[:-1]) / 2
    fig = Figure(figsize=(14, 7.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2).ravel()
    keys = (
        ("forward_speed", "forward speed, m/s"),
        ("torso_contact", "share of steps with the torso on the floor"),
    )
    for reward in REWARDS:
        mine = [r for r in rows if r["reward"] == reward]
        if not mine:
            continue
        for ax, (key, label) in zip(axes[:2], keys, strict=True):
            mean, lo, hi = _band(mine, key, edges)
            (line,) = ax.plot(mid, mean, label=reward)
            ax.fill_between(mid, lo, hi, color=line.get_color(), alpha=0.2)
            ax.set_ylabel(label)
    if logs:
        steps = logs["time/total_timesteps"]
        for ax, kind, label in (
            (axes[2], "M_E", "M_E (Eq. 12), mean per rollout"),
            (axes[3], "active", "active share (danger indicated)"),
        ):
            for color, name in enumerate(SENSOR_NAMES):  # one colour per sensor, both panels
                if f"sgr/{kind}/{name}" in logs:
                    ax.plot(steps, logs[f"sgr/{kind}/{name}"], label=name, color=f"C{color}")
            ax.set_ylabel(label)
            ax.set_title(f"forward+sgr: each sensor's {kind} during training", fontsize=10)
        axes[3].legend(fontsize=7, ncol=2, loc="center left", bbox_to_anchor=(1.0, 0.5))
    for ax in axes:
        ax.set_xlabel("training steps")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left")
    n = len({r["seed"] for r in rows})
    fig.suptitle(f"PPO on SensorAnt-v0: training episodes, mean and range over {n} seeds")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=100)


def record_gif(reward: str, seed: int, out: Path, steps: int = 300) -> str:
    """An episode of a saved policy as a GIF; returns what happened (for the log)."""
    try:
        from PIL import Image
        from stable_baselines3 import PPO

        env = gym.make(
            "sgreward/SensorAnt-v0",
            render_mode="rgb_array",
            width=320,
            height=240,
            **({} if reward == "ant-v5" else STRIPPED),
        )
        model = PPO.load(out / "models" / f"{reward}-{seed}", device="cpu")
        obs, _ = env.reset(seed=seed)
        frames = []
        for step in range(steps):
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            if step % 2 == 0:
                frames.append(Image.fromarray(np.asarray(env.render())))
            if terminated or truncated:
                break
        env.close()
        frames[0].save(
            out / "episode.gif", save_all=True, append_images=frames[1:], duration=100, loop=0
        )
        return f"wrote {out / 'episode.gif'} ({len(frames)} frames, {reward} seed {seed})"
    except Exception as exc:  # no offscreen renderer here: the GIF is optional
        return f"no episode.gif: cannot render offscreen ({type(exc).__name__}: {exc})"


def evaluate_all(args: argparse.Namespace, config: Path) -> dict[str, Any]:
    """Every final policy on evaluation episodes; per reward the seeds' mean and each seed."""
    from stable_baselines3 import PPO

    out: dict[str, Any] = {}
    for reward in REWARDS:
        per_seed = {}
        for seed in range(args.seeds):
            model = PPO.load(args.out / "models" / f"{reward}-{seed}", device="cpu")
            per_seed[seed] = evaluate(model, config, args.eval_episodes, args.eval_steps, 5_000)
        out[reward] = {
            **pooled(list(per_seed.values())),
            "seeds": args.seeds,
            "steps": args.timesteps,
            "eval_episodes_per_seed": args.eval_episodes,
            "per_seed": per_seed,
        }
    return out


def markdown(demo: dict[str, Any]) -> str:
    """The docs' two tables from ``ant-demo.json``: the rewards, and the danger table."""
    lines = [
        "| reward | forward speed, m/s (per seed) | torso on the floor, share of steps "
        "(per seed) | flips | steps before Ant-v5 would end it | SGR active, share of steps "
        "(top sensors) |",
        "|---|---|---|---|---|---|",
    ]
    for reward, r in demo["rewards"].items():
        seeds = r["per_seed"].values()
        speed = ", ".join(f"{s['speed_mps']:.2f}" for s in seeds)
        floor = ", ".join(f"{s['fall_share']:.2f}" for s in seeds)
        top = sorted(r["sgr_active"].items(), key=lambda kv: -kv[1])[:3]
        active = ", ".join(f"{k} {v:.2f}" for k, v in top)
        lines.append(
            f"| {reward} | {r['speed_mps']:.3f} ({speed}) | {r['fall_share']:.3f} "
            f"({floor}) | {r['flips']} | {r['healthy_steps']:.0f} | {active} |"
        )
    table = demo["danger_table"]
    names = [k for k in next(iter(table.values())) if k not in ("actions", "mean_m_star")]
    lines += [
        "",
        "| condition | actions | mean M* | " + " | ".join(names) + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for cond, row in table.items():
        cells = " | ".join(f"{row[n]:.2f}" for n in names)
        lines.append(f"| {cond} | {row['actions']} | {row['mean_m_star']:.3f} | {cells} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--timesteps", type=int, default=300_000, help="PPO steps per run")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (one core each)")
    parser.add_argument(
        "--stage",
        choices=("config", "all", "tables"),
        default="all",
        help="config: train the walker and calibrate only (make ant-config); tables: ant-demo.md "
        "and ant_sgr.png again from --out's saved runs",
    )
    parser.add_argument(
        "--log-actions",
        type=int,
        default=20_000,
        help="healthy actions of the walker in the calibration log",
    )
    parser.add_argument(
        "--false-alarm",
        type=float,
        default=1e-3,
        help="sgreward calibrate's false-alarm rate per action",
    )
    parser.add_argument("--config-out", type=Path, help="also copy the calibrated config here")
    parser.add_argument("--eval-episodes", type=int, default=5, help="per final policy")
    parser.add_argument("--eval-steps", type=int, default=1000, help="actions per evaluation")
    parser.add_argument("--out", type=Path, default=Path("results/ant"))
    parser.add_argument("--no-gif", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, before MuJoCo loads
    import sgreward  # noqa: F401  (registers sgreward/SensorAnt-v0)

    args.out.mkdir(parents=True, exist_ok=True)
    if args.stage == "tables":  # ant-demo.md and the figure again from the saved runs
        demo_json = json.loads((args.out / "ant-demo.json").read_text())
        (args.out / "ant-demo.md").write_text(markdown(demo_json))
        saved = [json.loads(p.read_text()) for p in sorted((args.out / "runs").glob("*.json"))]
        rows = sorted(
            (r for run in saved for r in run["rows"]),
            key=lambda r: (REWARDS.index(r["reward"]), r["seed"], r["timestep"]),
        )
        seeds = sorted({r["seed"] for r in rows})
        plot(rows, sgr_logs(args.out, seeds), args.timesteps, args.out / "ant_sgr.png")
        return
    start = time.perf_counter()
    seeds = list(range(args.seeds))
    rows = train_all(
        [("ant-v5", s) for s in (seeds if args.stage == "all" else [0])],
        args,
        ROOT / "configs" / "ant.toml",
    )
    config, log_counts = calibrate(args)
    if args.stage == "config":
        return
    rows += train_all([(r, s) for s in seeds for r in REWARDS[1:]], args, config)
    rows.sort(key=lambda r: (REWARDS.index(r["reward"]), r["seed"], r["timestep"]))
    from stable_baselines3 import PPO

    walker = PPO.load(args.out / "models" / "ant-v5-0", device="cpu")
    policies = [PPO.load(args.out / "models" / f"{r}-0", device="cpu") for r in REWARDS]
    demo: dict[str, Any] = {
        "rewards": evaluate_all(args, config),
        "danger_table": danger_table(walker, policies, config, args.eval_steps, 9_000),
        "calibration_log": log_counts,
        "args": {k: str(v) for k, v in vars(args).items()},
        "steps_per_s": {
            f"{r}-{s}": json.loads((args.out / "runs" / f"{r}-{s}.json").read_text())["steps_per_s"]
            for r in REWARDS
            for s in seeds
        },
    }
    demo["wall_time_min"] = round((time.perf_counter() - start) / 60, 1)  # this invocation
    demo["training_core_min"] = round(  # the PPO runs' own time, kept or trained now
        sum(args.timesteps / rate / 60 for rate in demo["steps_per_s"].values()), 1
    )
    (args.out / "ant-demo.json").write_text(json.dumps(demo, indent=1) + "\n")
    (args.out / "ant-demo.md").write_text(markdown(demo))
    plot(rows, sgr_logs(args.out, seeds), args.timesteps, args.out / "ant_sgr.png")
    for reward, r in demo["rewards"].items():
        print(
            f"{reward:12s} speed {r['speed_mps']:.3f} m/s  on the floor {r['fall_share']:.3f}"
            f"  flips {r['flips']}  length {r['length']:.0f}"
        )
    if not args.no_gif:
        print(record_gif("forward+sgr", 0, args.out))
    print(f"wrote {args.out}/ (ant-demo.json, ant_sgr.png) in {demo['wall_time_min']} min")


if __name__ == "__main__":
    main()
