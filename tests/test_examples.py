"""The examples (tiny budgets) and every snippet of the README's "Using SGR" section."""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from conftest import random_blocks
from sgreward import dump_config, paper_config
from sgreward.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SNIPPETS = ROOT / "README.md"
SECTION = "## Using SGR in your own work"


def load_example(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def frozenlake() -> ModuleType:
    return load_example("frozenlake_sgr")


def test_frozenlake_sgr_reaches_goal(frozenlake: ModuleType) -> None:
    result = frozenlake.run(episodes=100, seed=0, agents=5, eval_episodes=20)
    assert set(result) == {"success_rate_sgr", "success_rate_env"}
    print(f"FrozenLake greedy success: {result}")
    assert result["success_rate_sgr"] >= 0.7
    assert result["success_rate_sgr"] >= result["success_rate_env"]


def test_frozenlake_uses_no_hole_penalty(frozenlake: ModuleType) -> None:
    """Only SGR makes holes bad: the env's own reward there is 0, the probe's M* < 0."""
    from sgreward.gym import SGRReward

    env = frozenlake.make_env()
    probe = frozenlake.DepthProbe(env.unwrapped.desc, np.random.default_rng(0))
    wrapped = SGRReward(env, frozenlake.depth_generator(), sensors=probe, mode="add")
    holes = frozenlake.depth_map(env.unwrapped.desc) == frozenlake.DEPTH_HOLE
    rng = np.random.default_rng(1)
    wrapped.reset(seed=0)
    seen_hole = False
    for _ in range(400):
        obs, reward, terminated, truncated, info = wrapped.step(int(rng.integers(4)))
        sgr = info["sgr"]
        assert reward == sgr["env_reward"] + sgr["reward"]
        if holes[int(obs)]:
            seen_hole = True
            assert sgr["env_reward"] == 0.0
            assert sgr["reward"] < -0.3
        elif int(obs) != 15:
            assert sgr["env_reward"] == 0.0
            assert sgr["reward"] == 0.0
        if terminated or truncated:
            wrapped.reset()
    assert seen_hole


def test_frozenlake_main_runs() -> None:
    cmd = [sys.executable, str(EXAMPLES / "frozenlake_sgr.py"), "--episodes", "20", "--agents", "2"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120).stdout
    assert "SGR (r_env + M*)" in out
    assert re.search(r"^\s+20\s+\d+%\s+\d+%$", out, re.M)


def test_sb3_not_imported_by_sgreward() -> None:
    code = (
        "import sys, sgreward, sgreward.gym.reward, sgreward.gym.vector, sgreward.replay, "
        "sgreward.envs, sgreward.cli; "
        "print(sorted(m for m in ('stable_baselines3', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("algo", "steps"), [("DQN", 300), ("PPO", 128)])
def test_sb3_trains_on_sgr_reward(algo: str, steps: int) -> None:
    pytest.importorskip("stable_baselines3")
    example = load_example("sb3_pathgrid")
    extra: dict[str, Any] = {"n_steps": 64, "batch_size": 32} if algo == "PPO" else {}
    model, rec = example.train(steps, seed=0, algo=algo, **extra)
    assert model.num_timesteps >= steps
    assert len(rec.rewards) >= steps
    assert all(s is not None for s in rec.sgr), "every step must carry info['sgr']"
    for reward, sgr in zip(rec.rewards, rec.sgr, strict=True):
        # SB3's VecEnv stores rewards as float32.
        assert reward == pytest.approx(sgr["env_reward"] + sgr["reward"], abs=1e-6)
    assert any(s["reward"] < 0 for s in rec.sgr), "SGR should have flagged some danger"
    path, _ = example.greedy_path(model, max_steps=5)
    assert path[0] == "4a"


def snippet_blocks() -> list[tuple[str, str]]:
    text = SNIPPETS.read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return re.findall(r"```(\w+)\n(.*?)```", text[start : end if end > 0 else None], re.S)


def test_usage_snippets_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    blocks = snippet_blocks()
    langs = [lang for lang, _ in blocks]
    assert langs.count("python") >= 5
    assert langs.count("sh") == 1
    if not importlib.util.find_spec("stable_baselines3"):
        pytest.skip("the SB3 snippet needs the sb3 extra")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "robot.toml").write_text(dump_config(paper_config()), encoding="utf-8")
    rows = np.concatenate(random_blocks(np.random.default_rng(0), 3))
    with (tmp_path / "robot_log.csv").open("w") as f:
        f.write("time,vibration,temperature,collision\n")
        for t, row in enumerate(rows):
            f.write(f"{0.02 * t:.2f},{float(row[0])!r},{float(row[1])!r},{float(row[2])!r}\n")
    namespace: dict[str, Any] = {"__name__": "__snippets__"}
    for lang, code in blocks:
        if lang == "python":
            exec(compile(code, str(SNIPPETS), "exec"), namespace)
        else:
            for line in code.strip().splitlines():
                argv = shlex.split(line)
                assert argv[0] == "sgreward"
                assert main(argv[1:]) == 0
    out = capsys.readouterr().out
    assert "evaluated 3 actions from 300 rows" in out
    assert (tmp_path / "results" / "actions.csv").exists()
    assert (tmp_path / "results" / "evaluations.png").exists()
    assert namespace["model"].num_timesteps >= 300
