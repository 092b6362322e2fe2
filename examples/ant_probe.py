"""What a trained SensorAnt policy does, measured from the physics (used by ``ant_sgr.py``).

* :func:`log_walk`: a sensor log of a policy's normal operation for ``sgreward calibrate``
  (one row per physics sub-step, an ``action`` column, unhealthy actions dropped);
* :func:`evaluate`: evaluation episodes of a policy on the stripped SensorAnt (no
  termination, so every reward's policy is measured over the same 1000-step episodes):
  forward speed, share of steps with the torso on the floor, flips, and SGR's per-sensor
  danger rates (a fresh generator from the config per episode, evaluating but not
  rewarding);
* :func:`danger_table`: SGR's danger rates by what the Ant was physically doing, on
  held-out episodes: walking normally, fallen (torso on the floor, upright), flipped (torso
  upside down), or at a joint limit.

The Ant's state is read from MuJoCo, not from the sensors SGR rates: a contact between the
floor and the torso geom, the torso's up axis (``1 - 2 (qx^2 + qy^2)`` of its quaternion),
and each hinge's angle within ``LIMIT_MARGIN`` of its range.
"""

from __future__ import annotations

import csv
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

STRIPPED: dict[str, Any] = {
    "healthy_reward": 0.0,
    "terminate_when_unhealthy": False,
    "contact_cost_weight": 0.0,
}
LIMIT_MARGIN = 0.01  # rad: a hinge this close to an end of its range is "at its limit"
CONDITIONS = ("walking", "fallen", "flipped", "joint limit")


def physical_state(env: gym.Env[Any, Any]) -> dict[str, Any]:
    """The torso's floor contact, its up axis and whether a hinge is at its limit."""
    base: Any = env.unwrapped
    m, d = base.model, base.data
    floor, torso = m.geom("floor").id, m.geom("torso_geom").id
    pairs = d.contact.geom[: d.ncon]
    on_floor = bool(np.any((pairs.min(axis=1) == floor) & (pairs.max(axis=1) == torso)))
    qx, qy = d.qpos[4], d.qpos[5]
    hinges = range(1, m.njnt)
    q = np.array([d.qpos[m.jnt_qposadr[j]] for j in hinges])
    lo, hi = m.jnt_range[1:].T
    at_limit = bool(np.any((q - lo < LIMIT_MARGIN) | (hi - q < LIMIT_MARGIN)))
    return {
        "on_floor": on_floor,
        "up_z": float(1.0 - 2.0 * (qx * qx + qy * qy)),
        "at_limit": at_limit,
        "z": float(d.qpos[2]),
    }


def healthy(state: dict[str, Any]) -> bool:
    """Normal operation: upright, torso off the floor, within Ant-v5's healthy height."""
    return not state["on_floor"] and state["up_z"] > 0.5 and 0.2 <= state["z"] <= 1.0


def condition(state: dict[str, Any], walker: bool) -> str | None:
    """One of :data:`CONDITIONS`, or ``None`` for a state that is none of them.

    ``walking`` is a healthy action of the walker (joint-limit hits included: they are
    part of its normal gait); ``joint limit`` a healthy action of another policy with a
    hinge at its limit.
    """
    if state["up_z"] < 0.0:
        return "flipped"
    if state["on_floor"]:
        return "fallen"
    if walker:
        return "walking" if healthy(state) else None
    return "joint limit" if state["at_limit"] and healthy(state) else None


def log_walk(model: Any, path: Path, actions: int, seed: int) -> dict[str, int]:
    """Write ``actions`` healthy actions of ``model`` walking on Ant-v5's own env to ``path``.

    The policy acts stochastically, as it does in training (its exploration is part of
    its normal operation); actions in which the Ant is unhealthy are left out.
    """
    from sgreward.envs.mujoco import SENSOR_NAMES

    env = gym.make("sgreward/SensorAnt-v0")
    kept = dropped = episodes = 0
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["action", *SENSOR_NAMES])
        while kept < actions:
            obs, _ = env.reset(seed=seed + episodes)
            episodes += 1
            done = False
            while not done and kept < actions:
                act, _ = model.predict(obs, deterministic=False)
                obs, _, terminated, truncated, info = env.step(act)
                done = terminated or truncated
                if not healthy(physical_state(env)):
                    dropped += 1
                    continue
                writer.writerows([kept, *map(repr, r)] for r in info["sensors"].tolist())
                kept += 1
    env.close()
    return {"actions": kept, "dropped_unhealthy": dropped, "episodes": episodes}


def _sgr_env(config: Path, max_steps: int, **kwargs: Any) -> Any:
    from sgreward import RewardGenerator, load_config
    from sgreward.gym import SGRReward

    env = gym.make("sgreward/SensorAnt-v0", max_episode_steps=max_steps, **kwargs)
    generator = RewardGenerator.from_config(load_config(config))
    return SGRReward(env, generator, reset_generator=True)  # the reward itself is not used


#: Torso orientations to start from (quaternions w, x, y, z): on its back, on its side.
STARTS = {
    "flipped": (0.0, 1.0, 0.0, 0.0),
    "side": (0.7071067811865476, 0.7071067811865476, 0.0, 0.0),
}


def rollout(env: Any, policy: Any, seed: int, start: str = "upright") -> list[dict[str, Any]]:
    """One episode; per action the physical state, x velocity and SGR's evaluation.

    ``policy(obs)`` gives the action; SGR's generator restarts from the config each episode;
    ``start`` is ``"upright"`` (the env's reset) or one of :data:`STARTS`.
    """
    obs, _ = env.reset(seed=seed)
    if start != "upright":
        base = env.unwrapped
        qpos, qvel = base.data.qpos.copy(), base.data.qvel.copy()
        qpos[2], qpos[3:7] = 0.4, STARTS[start]
        base.set_state(qpos, qvel)
        obs = base._get_obs()
    steps, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
        sgr = info["sgr"]
        steps.append(
            {
                **physical_state(env),
                "x_velocity": float(info["x_velocity"]),
                "active": {k: bool(v) for k, v in sgr["active"].items()},
                "m_star": float(sgr["reward"]),
            }
        )
    return steps


def episode_stats(steps: list[dict[str, Any]]) -> dict[str, Any]:
    """Forward speed, floor share, flips (entries into upside down) and SGR's active shares."""
    up = np.array([s["up_z"] for s in steps])
    names = list(steps[0]["active"])
    unhealthy = [i for i, s in enumerate(steps) if not 0.2 <= s["z"] <= 1.0]
    return {
        "healthy_steps": unhealthy[0] if unhealthy else len(steps),
        "speed_mps": float(np.mean([s["x_velocity"] for s in steps])),
        "fall_share": float(np.mean([s["on_floor"] for s in steps])),
        "flips": int(np.sum((up[1:] < 0) & (up[:-1] >= 0)) + (up[0] < 0)),
        "length": len(steps),
        "sgr_active": {n: float(np.mean([s["active"][n] for s in steps])) for n in names},
    }


def evaluate(model: Any, config: Path, episodes: int, steps: int, seed: int) -> dict[str, Any]:
    """Mean :func:`episode_stats` of a policy (deterministic) over evaluation episodes."""
    env = _sgr_env(config, steps, **STRIPPED)
    runs = [
        episode_stats(rollout(env, lambda o: model.predict(o, deterministic=True)[0], seed + e))
        for e in range(episodes)
    ]
    env.close()
    return {**pooled(runs), "episodes": episodes}


def pooled(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Means of the measures and SGR's active shares over ``runs``, the flips summed."""
    names = list(runs[0]["sgr_active"])
    return {
        **{
            k: float(np.mean([r[k] for r in runs]))
            for k in ("speed_mps", "fall_share", "length", "healthy_steps")
        },
        "flips": int(sum(r["flips"] for r in runs)),
        "sgr_active": {n: float(np.mean([r["sgr_active"][n] for r in runs])) for n in names},
    }


def danger_table(
    walker: Any, policies: list[Any], config: Path, steps: int, seed: int
) -> dict[str, Any]:
    """SGR's active share per sensor by physical condition, on held-out episodes.

    Episodes: the walker acting stochastically on Ant-v5's env (10, seeds after the
    calibration log's), each policy in ``policies`` and uniform random controls on the
    stripped env, and random controls from an upside-down start and from a start on the
    side (the Ant falls onto its torso, or rolls over).
    """
    rng = np.random.default_rng(seed)
    walk_env = _sgr_env(config, steps)
    stripped = _sgr_env(config, steps, **STRIPPED)
    sample = lambda o: rng.uniform(-1, 1, 8).astype(np.float32)  # noqa: E731
    walks = 10
    rolls = [rollout(walk_env, lambda o: walker.predict(o)[0], seed + i) for i in range(walks)]
    rolls += [rollout(stripped, lambda o, p=p: p.predict(o)[0], seed + 10) for p in policies]
    rolls += [rollout(stripped, sample, seed + 20 + i) for i in range(2)]
    rolls += [rollout(stripped, sample, seed + 30 + i, start="flipped") for i in range(2)]
    rolls += [rollout(stripped, sample, seed + 40 + i, start="side") for i in range(2)]
    walk_env.close()
    stripped.close()
    counts: Counter[str] = Counter()
    active: defaultdict[str, Counter[str]] = defaultdict(Counter)
    m_star: defaultdict[str, float] = defaultdict(float)
    for i, roll in enumerate(rolls):
        for s in roll:
            cond = condition(s, walker=i < walks)
            if cond is None:
                continue
            counts[cond] += 1
            m_star[cond] += s["m_star"]
            active[cond]["any"] += any(s["active"].values())
            for name, on in s["active"].items():
                active[cond][name] += on
    names = [*rolls[0][0]["active"], "any"]
    return {
        cond: {
            "actions": counts[cond],
            "mean_m_star": m_star[cond] / max(counts[cond], 1),
            **{n: active[cond][n] / max(counts[cond], 1) for n in names},
        }
        for cond in CONDITIONS
    }
