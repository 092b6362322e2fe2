"""The self-rewarding MuJoCo Ant (optional extras mujoco and sb3; installed by make test)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from _support import ROOT

mujoco = pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")

import sgreward.envs  # noqa: E402
from sgreward import RewardGenerator, load_config  # noqa: E402
from sgreward.envs.mujoco import SENSOR_NAMES, SENSOR_UNITS, SensorAntEnv, TrotGait  # noqa: E402
from sgreward.gym import SGRReward  # noqa: E402

ANT_CONFIG = ROOT / "configs" / "ant.toml"


def test_sensor_block_shape_names_and_values():
    env = gym.make(sgreward.envs.ANT_ENV_ID)
    assert env.spec.max_episode_steps == 1000
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    block = info["sensors"]
    assert block.shape == (env.unwrapped.frame_skip, len(SENSOR_NAMES)) == (5, 10)
    assert info["sensor_names"] == SENSOR_NAMES
    assert set(SENSOR_UNITS) == set(SENSOR_NAMES)
    assert np.isfinite(block).all()
    assert (block >= 0).all()  # norms, contact forces, |torque|, temperatures
    gear = env.unwrapped.model.actuator_gear[:, 0]
    assert block[:, SENSOR_NAMES.index("torque")].max() <= gear.max() + 1e-9
    assert (block[:, SENSOR_NAMES.index("motor_temp")] >= 25.0).all()


def test_standing_still_reads_gravity_and_four_feet():
    env = SensorAntEnv()
    env.reset(seed=0)
    for _ in range(60):
        _, _, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    mean = dict(zip(SENSOR_NAMES, info["sensors"].mean(axis=0), strict=True))
    assert mean["accel"] == pytest.approx(9.81, abs=0.05)  # specific force at rest
    assert mean["gyro"] < 0.1
    assert mean["torso_touch"] == 0.0
    weight = -env.model.opt.gravity[2] * env.model.body_subtreemass[1]
    feet = sum(mean[f"foot_{i}"] for i in range(1, 5))
    assert feet == pytest.approx(weight, rel=0.05)  # the feet carry the Ant
    assert mean["motor_temp"] == 25.0  # no control, no heating


@pytest.mark.filterwarnings("ignore:.*Box observation space:UserWarning")  # Ant-v5's own
def test_passes_gymnasiums_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make(sgreward.envs.ANT_ENV_ID).unwrapped, skip_render_check=True)


def test_without_capture_steps_as_ant_v5():
    plain = gym.make("Ant-v5")
    ours = SensorAntEnv(capture_sensors=False)
    a, _ = plain.reset(seed=3)
    b, _ = ours.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    action = np.full(8, 0.3, dtype=np.float32)
    for _ in range(5):
        a, ra, *_ = plain.step(action)
        b, rb, _, _, info = ours.step(action)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)  # the added sites and sensors do
    assert ra == pytest.approx(rb, abs=1e-12)  # not touch the dynamics
    assert "sensors" not in info


def _trot_config() -> Any:
    """A config calibrated on the scripted walk (``configs/ant.toml`` is calibrated on a
    PPO walker, whose gait differs: it rates the scripted walk's joint-limit hits)."""
    from sgreward.calibration import calibrate
    from sgreward.core.sensor import SensorSpec

    env, gait = SensorAntEnv(terminate_when_unhealthy=False), TrotGait()
    rng, blocks = np.random.default_rng(3), []
    for seed in (10, 11):
        env.reset(seed=seed)
        for step in range(700):
            u = np.clip(gait.action(env, step) + rng.normal(0, 0.1, 8), -1, 1)
            blocks.append(env.step(u.astype(np.float32))[4]["sensors"])
    names = [
        SensorSpec("torso_touch", 0.0, 20.0) if n == "torso_touch" else n for n in SENSOR_NAMES
    ]
    return calibrate(blocks, names, base=load_config(ROOT / "configs" / "ant-base.toml"))


def _mean_sgr_reward(config: Any, flip: bool, seed: int = 0) -> tuple[float, dict[str, float]]:
    env = SGRReward(
        gym.make(sgreward.envs.ANT_ENV_ID, terminate_when_unhealthy=False),
        RewardGenerator.from_config(config),
        mode="replace",
    )
    env.reset(seed=seed)
    ant, gait = env.unwrapped, TrotGait()
    for step in range(100):  # walk: the generator settles on normal operation
        env.step(gait.action(ant, step))
    if flip:  # on its back: torso on the ground, feet in the air
        qpos = ant.data.qpos.copy()
        qpos[2], qpos[3:7] = 0.3, (0.0, 1.0, 0.0, 0.0)
        ant.set_state(qpos, np.zeros_like(ant.data.qvel))
    rewards = []
    for step in range(100, 200):
        _, reward, _, _, info = env.step(gait.action(ant, step))
        rewards.append(reward)
    return float(np.mean(rewards)), info["sgr"]["evaluations"]


def test_a_flipped_ant_rewards_itself_less_than_a_walking_one():
    config = _trot_config()
    walking, _ = _mean_sgr_reward(config, flip=False)
    flipped, evaluations = _mean_sgr_reward(config, flip=True)
    assert walking > -0.05  # calibrated on this walk: it barely fires on it
    assert flipped < walking - 0.2
    assert evaluations["torso_touch"] < 0.5  # the torso's touch sensor says why


def test_the_shipped_config_rates_a_flip_below_the_scripted_walk():
    """``configs/ant.toml`` (calibrated on the PPO walker) already rates the scripted walk
    dangerous (its joint-limit hits); a flip lower still, through the torso's touch."""
    config = load_config(ANT_CONFIG)
    walking, _ = _mean_sgr_reward(config, flip=False)
    flipped, evaluations = _mean_sgr_reward(config, flip=True)
    assert flipped < walking - 0.2
    assert evaluations["torso_touch"] < 0.5


def test_walking_gait_walks():
    env = SensorAntEnv()
    env.reset(seed=1)
    x0, gait = env.data.qpos[0], TrotGait()
    for step in range(300):
        _, _, terminated, _, _ = env.step(gait.action(env, step))
        assert not terminated
    assert (env.data.qpos[0] - x0) / (300 * env.dt) > 0.3  # m/s forward


def test_ppo_smoke_with_sgr_and_the_logger_callback(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import KVWriter, Logger

    from sgreward.sb3 import SGRLoggerCallback

    class Capture(KVWriter):  # type: ignore[misc]
        def __init__(self) -> None:
            self.records: list[dict[str, Any]] = []

        def write(self, key_values: dict[str, Any], key_excluded: Any, step: int = 0) -> None:
            self.records.append(dict(key_values))

    generator = RewardGenerator.from_config(load_config(ANT_CONFIG))
    env = SGRReward(gym.make(sgreward.envs.ANT_ENV_ID, max_episode_steps=100), generator)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    capture = Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    model.learn(256, callback=SGRLoggerCallback())
    keys = set().union(*capture.records)
    assert {"sgr/reward", "sgr/env_reward"} <= keys
    assert {f"sgr/M_E/{n}" for n in SENSOR_NAMES} <= keys
    assert {f"sgr/active/{n}" for n in SENSOR_NAMES} <= keys
    last = capture.records[-1]
    assert -1.0 <= last["sgr/reward"] <= 1.0
    assert all(0.0 <= last[f"sgr/active/{n}"] <= 1.0 for n in SENSOR_NAMES)
    # the agent and the generator's learned state are saved and loaded together
    model.save(tmp_path / "ppo")
    generator.save(tmp_path / "sgr.npz")
    twin = RewardGenerator.load(tmp_path / "sgr.npz")
    for key, value in generator.state._asdict().items():
        if key == "scratch":  # work space, not learned state: never saved
            continue
        np.testing.assert_array_equal(value, getattr(twin.state, key), err_msg=key)
    PPO.load(tmp_path / "ppo", device="cpu")


def test_the_docs_ant_table_is_the_committed_run():
    """docs/ant.md's result table shows docs/results/ant-demo.json (make demo-ant), rounded."""
    import json
    import re

    demo = json.loads((ROOT / "docs" / "results" / "ant-demo.json").read_text())["rewards"]
    page = (ROOT / "docs" / "ant.md").read_text()
    for reward, row in demo.items():
        line = re.search(rf"^\| \**{re.escape(reward)}\** \|(.*)$", page, re.M)
        assert line is not None, reward
        cells = [c.strip().strip("*") for c in line.group(1).split("|")]
        assert cells[0].split()[0].strip("*") == f"{row['speed_mps']:.3f}"
        assert cells[1].split()[0].strip("*") == f"{row['fall_share']:.3f}"
        assert cells[2] == str(row["flips"])
        assert cells[3] == f"{row['healthy_steps']:.0f}"
        assert row["steps"] == 300_000
        assert row["seeds"] == 3
