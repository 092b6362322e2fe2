"""The examples (tiny budgets), and every code block of the docs and the README.

Each page's ```python blocks run in order in one namespace, in an empty folder (a block
marked with a ``<!-- no-test -->`` line just before it is skipped; a ```sh block marked
``<!-- run -->`` runs its ``sgreward`` lines in the same folder), and every block pastes
into an interactive Python: a compound statement ends at the first blank line there, so
code that follows an indented block must come after a blank line.
"""

from __future__ import annotations

import codeop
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

import sgreward
from conftest import EXAMPLES, load_example
from sgreward.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
NO_TEST = "<!-- no-test -->"
RUN = "<!-- run -->"
#: Optional dependencies: a page whose blocks import one is skipped where it is missing.
OPTIONAL = ("stable_baselines3", "mujoco", "optuna", "dask")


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


def test_r3_thresholds_main_prints_every_reading() -> None:
    cmd = [
        sys.executable,
        str(EXAMPLES / "r3_thresholds.py"),
        "--trials",
        "2",
        "--gamma-e",
        "0.0267",
    ]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300).stdout
    assert "Eq. 15's sign change: M_E = 0.2231" in out
    rows = [line for line in out.splitlines() if " R3 " in line]
    assert [line.split()[:2] for line in rows] == [
        list(r) for r in load_example("r3_thresholds").READINGS
    ]
    assert all(line.endswith(("R3 holds", "R3 fails")) for line in rows)


@pytest.mark.slow
def test_hopper_calibrates_trains_checkpoints_and_resumes(tmp_path: Path) -> None:
    """examples/hopper_sgr.py at a tiny budget: 2 SubprocVecEnv workers, 128 + 128 steps."""
    pytest.importorskip("mujoco")
    pytest.importorskip("stable_baselines3")
    example = load_example("hopper_sgr")
    example.main(
        ["--normal", "300", "--false-alarm", "0.05", "--steps", "128", "--envs", "2",
         "--n-steps", "32", "--out", str(tmp_path)]
    )  # fmt: skip
    assert (tmp_path / "ppo_128_steps.zip").is_file()
    assert (tmp_path / "ppo_vecnormalize_128_steps.pkl").is_file()
    assert sorted(p.name for p in (tmp_path / "ppo_sgr_128_steps").iterdir()) == [
        "generator_0.npz",
        "generator_1.npz",
    ]
    config = sgreward.load_config(tmp_path / "hopper.toml")
    assert [s.predictor.kind for s in config.sensors] == ["linear"] * 4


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


class Block:
    """A fenced code block of a page."""

    def __init__(self, page: Path, lang: str, code: str, line: int, marker: str) -> None:
        self.page, self.lang, self.code, self.line, self.marker = page, lang, code, line, marker

    def __repr__(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def page_blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
        line = text.count("\n", 0, m.start()) + 2
        out.append(Block(page, m.group(1), m.group(2), line, before))
    return out


def python_blocks() -> list[Block]:
    return [b for page in PAGES for b in page_blocks(page) if b.lang == "python"]


def pastes_into_repl(code: str) -> str | None:
    """Feed ``code`` line by line as ``code.InteractiveConsole`` does; the first error, or None.

    Nothing runs: each statement the console would run is only compiled, so this checks
    what pasting does (a compound statement ends at the first blank line).
    """
    buffer: list[str] = []
    for number, line in enumerate([*code.splitlines(), ""], 1):
        buffer.append(line)
        try:
            compiled = codeop.compile_command("\n".join(buffer), "<paste>", "single")
        except (SyntaxError, ValueError, OverflowError) as exc:
            return f"line {number}: {type(exc).__name__}: {exc}"
        if compiled is not None:
            buffer = []
    return None if not buffer else f"incomplete at the end: {buffer!r}"


def test_the_repl_check_catches_a_dedent_without_a_blank_line() -> None:
    assert pastes_into_repl("for i in range(2):\n    x = i\nprint(x)\n") is not None
    assert pastes_into_repl("def f():\n    a = 1\n\n    return a\n") is not None
    assert pastes_into_repl("for i in range(2):\n    x = i\n\nprint(x)\n") is None
    assert pastes_into_repl('s = """a\n\nb"""\nprint(s)\n') is None


@pytest.mark.parametrize("block", python_blocks(), ids=repr)
def test_block_pastes_into_a_repl(block: Block) -> None:
    error = pastes_into_repl(block.code)
    assert error is None, f"{block}: {error}"


def test_the_docs_have_code() -> None:
    blocks = python_blocks()
    assert len(blocks) >= 15
    skipped = [b for b in blocks if b.marker == NO_TEST]
    assert len(skipped) <= 5, f"keep the untested blocks few: {skipped}"


def _missing_optional(blocks: list[Block]) -> str | None:
    for name in OPTIONAL:
        needed = any(re.search(rf"\b(import|from) {name}\b", b.code) for b in blocks)
        if needed and importlib.util.find_spec(name) is None:
            return name
    return None


PAGES_WITH_CODE = [p for p in PAGES if any(b.lang == "python" for b in page_blocks(p))]


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=lambda p: str(p.relative_to(ROOT)))
def test_page_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = [b for b in page_blocks(page) if b.marker != NO_TEST]
    missing = _missing_optional([b for b in blocks if b.lang == "python"])
    if missing:
        pytest.skip(f"{page.name} needs the optional {missing}")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, Any] = {"__name__": "__main__"}
    for block in blocks:
        if block.lang == "python":
            exec(compile(block.code, f"{block}", "exec"), namespace)
        elif block.lang == "sh" and block.marker == RUN:
            for line in block.code.strip().splitlines():
                argv = shlex.split(line)
                assert argv[0] == "sgreward", f"{block}: only sgreward commands run"
                assert main(argv[1:]) == 0, f"{block}: {line}"
