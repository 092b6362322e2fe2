"""SGR as the reward of a learning agent: its cost beside the simulator's, as ratios.

Measured interleaved in one process (each repeat times every variant once, in turn), the
medians of ``--repeats`` repeats:

1. Env steps per second with random actions: Hopper-v5 bare, + ``SGRReward`` with the
   linear predictor (one input per step, 4 sensors from the observation: height, |tilt|,
   the fastest joint, |forward speed|; calibrated from 4,000 healthy random-action steps),
   + ``SGRReward`` with the paper's SVR predictor on the same constants; PathGrid-v0 bare
   and with the paper's config; SensorAnt-v0 bare and with ``configs/ant.toml``.
   Goals: Hopper linear >= 0.9x, SVR >= 0.6x.
2. Microseconds per action of a (1, 4) block, linear predictor: ``evaluate_action`` and
   ``begin_action/observe/end_action`` (goal <= 10 us).
3. 16 Hoppers under ``gymnasium.vector.SyncVectorEnv``: bare, and with
   ``SGRVectorReward`` (one compiled call per vector step); SGR's cost per env-step
   (goal <= 2 us) and the ratio (goal >= 0.95x).
4. A fresh process with a warm numba cache: seconds from the start of its script to its
   first reward (imports included; goal <= 0.5 s); with an empty cache (goal <= 15 s).

Writes ``OUT/rl.json`` and ``OUT/rl.md`` (the table docs/performance.md shows). Usage:
``python benchmarks/rl.py [--repeats 5] [--steps 3000] [--quick] [--out results/bench]``;
``--quick`` skips the subprocess runs of 4.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sgreward
from sgreward import RewardGenerator
from sgreward.gym import SGRReward, SGRVectorReward

ROOT = Path(__file__).resolve().parent.parent
#: Steps of a timed chunk, and chunks per repeat (see :func:`interleaved`).
CHUNK, ROUNDS = 500, 6
HOPPER_SENSORS = ("height", "tilt", "joint_speed", "speed")


def hopper_sensors(obs: Any, info: dict[str, Any]) -> np.ndarray:
    """Hopper-v5's observation as 4 sensors: one input ``(4,)`` per step.

    Written on Python floats (1.5 us; numpy calls on the 11 entries take 6.5 us): this is
    the user's code, timed with SGR's, and a user would write it so.
    """
    o = obs.tolist()
    return np.array([o[0], abs(o[1]), max(abs(o[8]), abs(o[9]), abs(o[10])), abs(o[5])])


def hopper_vector_sensors(obs: Any, infos: dict[str, Any]) -> np.ndarray:
    """:func:`hopper_sensors` of every sub-env: ``(num_envs, 4)``."""
    size = np.abs(np.asarray(obs))
    rows: np.ndarray = size[:, [0, 1, 8, 5]]  # a fresh array
    rows[:, 0] = obs[:, 0]
    rows[:, 2] = size[:, 8:11].max(axis=1)
    return rows


def healthy_log(steps: int, seed: int = 0) -> np.ndarray:
    """Sensor rows of ``steps`` healthy random-action Hopper-v5 steps (unhealthy ones left out)."""
    env = gym.make("Hopper-v5")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows: list[np.ndarray] = []
    while len(rows) < steps:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3))
        if terminated:  # the unhealthy step ends the episode; it is not normal operation
            obs, _ = env.reset()
            continue
        rows.append(hopper_sensors(obs, {}))
        if truncated:
            obs, _ = env.reset()
    return np.array(rows)


def hopper_config(steps: int = 4000) -> sgreward.SGRConfig:
    """The Hopper's sensors calibrated from healthy operation (linear predictor)."""
    return sgreward.calibrate(
        healthy_log(steps), list(HOPPER_SENSORS), false_alarm=1e-3, inputs_per_action=1,
        directions="auto",
    )  # fmt: skip


def steps_per_second(env: gym.Env[Any, Any], actions: np.ndarray) -> float:
    """Steps per second of ``env`` on the given actions (resetting where episodes end).

    The env goes on from where the last call left it (one reset at its first call), so
    that chunks of one long run can be timed in turn with other variants' chunks.
    """
    if not getattr(env, "_bench_started", False):
        env.reset(seed=0)
        env._bench_started = True  # type: ignore[attr-defined]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def interleaved(variants: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """The median of each variant's measure over ``repeats`` rounds, the variants in turn.

    Short rounds, many of them, so that other work on the machine slows every variant
    alike (beside a busy process, three runs of 5 rounds of 3,000 steps gave the Hopper
    ratios 0.65, 0.77 and 0.70).
    """
    runs: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(repeats):
        for name, measure in variants.items():
            runs[name].append(measure())
    return {name: statistics.median(values) for name, values in runs.items()}


def env_rows(config: sgreward.SGRConfig, repeats: int, steps: int) -> list[dict[str, Any]]:
    """Goal 1: steps per second, bare and with SGR, of the three envs."""
    import sgreward.envs

    rng = np.random.default_rng(1)
    hopper_actions = rng.uniform(-1, 1, (steps, 3))
    svr = config.with_predictor(kind="svr")
    envs: dict[str, gym.Env[Any, Any]] = {
        "Hopper-v5": gym.make("Hopper-v5"),
        "Hopper-v5 + SGRReward, linear": SGRReward(gym.make("Hopper-v5"), config, hopper_sensors),
        "Hopper-v5 + SGRReward, SVR": SGRReward(gym.make("Hopper-v5"), svr, hopper_sensors),
    }
    actions: dict[str, np.ndarray] = dict.fromkeys(envs, hopper_actions)
    grid_actions = rng.integers(0, 4, steps // 10)
    envs["PathGrid-v0"] = gym.make("sgreward/PathGrid-v0")
    envs["PathGrid-v0 + SGRReward, paper"] = SGRReward(
        gym.make("sgreward/PathGrid-v0"), sgreward.paper_config()
    )
    ant_actions = rng.uniform(-1, 1, (steps // 2, 8))
    envs["SensorAnt-v0"] = gym.make("sgreward/SensorAnt-v0")
    envs["SensorAnt-v0 + SGRReward, ant.toml"] = SGRReward(
        gym.make("sgreward/SensorAnt-v0"), sgreward.load_config(ROOT / "configs" / "ant.toml")
    )
    for name in envs:
        if name.startswith("PathGrid"):
            actions[name] = grid_actions
        elif name.startswith("SensorAnt"):
            actions[name] = ant_actions
    for name, env in envs.items():  # warm: compile or load the kernels, fill the histories
        steps_per_second(env, actions[name][:200])

    chunks = {name: np.array_split(a, max(1, len(a) // CHUNK)) for name, a in actions.items()}
    turn = dict.fromkeys(envs, 0)

    def measure(name: str) -> Callable[[], float]:
        def chunk() -> float:  # the next chunk of the env's actions, in a cycle
            turn[name] += 1
            return steps_per_second(envs[name], chunks[name][turn[name] % len(chunks[name])])

        return chunk

    medians = interleaved({name: measure(name) for name in envs}, repeats * ROUNDS)
    rows = []
    for name, rate in medians.items():
        bare = medians[name.split(" + ")[0]]
        rows.append({"env": name, "steps_per_s": rate, "ratio": rate / bare})
    return rows


def action_costs(config: sgreward.SGRConfig, repeats: int, n: int = 5000) -> dict[str, float]:
    """Goal 2: microseconds per action of a (1, 4) block, batch and streaming."""
    log = healthy_log(n + 200, seed=3)
    gen = RewardGenerator.from_config(config)
    for row in log[:200]:
        gen.evaluate_action(row.reshape(1, 4))
    blocks = [row.reshape(1, 4) for row in log[200:]]

    def batch() -> float:
        twin = gen.copy()
        start = time.perf_counter()
        for block in blocks:
            twin.evaluate_action(block)
        return (time.perf_counter() - start) / len(blocks) * 1e6

    def streaming() -> float:
        twin = gen.copy()
        start = time.perf_counter()
        for block in blocks:
            twin.begin_action()
            twin.observe(block[0])
            twin.end_action()
        return (time.perf_counter() - start) / len(blocks) * 1e6

    return interleaved({"evaluate_action": batch, "begin/observe/end": streaming}, repeats)


def vector_rows(config: sgreward.SGRConfig, repeats: int, steps: int) -> dict[str, float]:
    """Goal 3: 16 Hoppers, bare and with SGRVectorReward (one call per vector step)."""
    n_envs, vsteps = 16, max(steps // 16, 50)
    actions = np.random.default_rng(2).uniform(-1, 1, (vsteps, n_envs, 3))
    bare = gym.vector.SyncVectorEnv([lambda: gym.make("Hopper-v5")] * n_envs)
    wrapped = SGRVectorReward(
        gym.vector.SyncVectorEnv([lambda: gym.make("Hopper-v5")] * n_envs),
        config,
        sensors=hopper_vector_sensors,
    )

    chunks = np.array_split(actions, max(1, vsteps * n_envs // CHUNK))
    turn = {"bare": 0, "sgr": 0}
    bare.reset(seed=0), wrapped.reset(seed=0)

    def rate(name: str, envs: Any) -> float:  # the next chunk, in a cycle (no resets:
        turn[name] += 1  # the vector env resets its sub-envs itself)
        chunk = chunks[turn[name] % len(chunks)]
        start = time.perf_counter()
        for action in chunk:
            envs.step(action)
        return len(chunk) * n_envs / (time.perf_counter() - start)

    rate("bare", bare), rate("sgr", wrapped)  # warm
    medians = interleaved(
        {"bare": lambda: rate("bare", bare), "sgr": lambda: rate("sgr", wrapped)},
        repeats * ROUNDS,
    )
    per_env_step_us = (1 / medians["sgr"] - 1 / medians["bare"]) * 1e6
    return {
        "bare_env_steps_per_s": medians["bare"],
        "sgr_env_steps_per_s": medians["sgr"],
        "ratio": medians["sgr"] / medians["bare"],
        "sgr_us_per_env_step": per_env_step_us,
    }


_FIRST_REWARD = """
import time
start = time.perf_counter()
import numpy as np
import sgreward
gen = sgreward.RewardGenerator.from_config(sgreward.load_config({path!r}))
gen.evaluate_action(np.array([1.2, 0.1, 2.0, 0.5]))
print(time.perf_counter() - start)
"""


def first_reward(config_path: Path, cache: str | None) -> float:
    """Goal 4: seconds from a fresh script's start to its first reward."""
    env = dict(os.environ)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    code = _FIRST_REWARD.format(path=str(config_path))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    return float(out.stdout.strip().splitlines()[-1])


def table(result: dict[str, Any]) -> str:
    """The Markdown table of docs/performance.md."""
    lines = ["| measure | value | goal |", "|---|---|---|"]
    goals = {
        "Hopper-v5 + SGRReward, linear": ">= 0.9x",
        "Hopper-v5 + SGRReward, SVR": ">= 0.6x",
    }
    for row in result["envs"]:
        if " + " in row["env"]:
            goal = goals.get(row["env"], "")
            lines.append(
                f"| {row['env']}: steps/s (ratio to bare) | {row['steps_per_s']:,.0f} "
                f"({row['ratio']:.2f}x) | {goal} |"
            )
        else:
            lines.append(f"| {row['env']}: steps/s | {row['steps_per_s']:,.0f} | |")
    for name, us in result["action_us"].items():
        lines.append(f"| {name}, (1, 4) block, linear: us per action | {us:.1f} | <= 10 |")
    vec = result["vector"]
    lines.append(
        f"| 16 Hoppers, SyncVectorEnv + SGRVectorReward: ratio | {vec['ratio']:.3f}x | >= 0.95x |"
    )
    lines.append(
        f"| 16 Hoppers: SGR's cost per env-step, us | {vec['sgr_us_per_env_step']:.2f} | <= 2 |"
    )
    for key, goal in (("first_reward_warm_s", "<= 0.5"), ("first_reward_cold_s", "<= 15")):
        if key in result:
            label = "warm" if "warm" in key else "empty"
            lines.append(
                f"| fresh process, {label} numba cache: s to first reward | "
                f"{result[key]:.2f} | {goal} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    parser.add_argument("--steps", type=int, default=3000, help="Hopper steps per round")
    parser.add_argument("--quick", action="store_true", help="skip the fresh-process runs")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print("calibrating the Hopper's sensors from 4,000 healthy steps ...", flush=True)
    config = hopper_config()
    config_path = args.out / "hopper.toml"
    config_path.write_text(sgreward.dump_config(config))
    load = os.getloadavg()[0]
    result: dict[str, Any] = {"machine": platform.platform(), "cpus": os.cpu_count()}
    result["load_before"] = load
    print("1. env steps per second ...", flush=True)
    result["envs"] = env_rows(config, args.repeats, args.steps)
    print("2. microseconds per action ...", flush=True)
    result["action_us"] = action_costs(config, args.repeats)
    print("3. 16 Hoppers in a SyncVectorEnv ...", flush=True)
    result["vector"] = vector_rows(config, args.repeats, args.steps)
    if not args.quick:
        print("4. a fresh process's first reward ...", flush=True)
        first_reward(config_path, None)  # the cache warm for this config
        result["first_reward_warm_s"] = statistics.median(
            first_reward(config_path, None) for _ in range(args.repeats)
        )
        with tempfile.TemporaryDirectory() as empty:
            result["first_reward_cold_s"] = first_reward(config_path, empty)
    result["load_after"] = os.getloadavg()[0]
    (args.out / "rl.json").write_text(json.dumps(result, indent=2) + "\n")
    text = table(result)
    (args.out / "rl.md").write_text(text)
    print(text)
    print(f"load average {result['load_before']:.2f} before, {result['load_after']:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
