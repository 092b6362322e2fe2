"""The README's code runs as printed, and opens with the two set-up commands."""

from __future__ import annotations

from _support import ROOT
from _support.docs import page_blocks

README = ROOT / "README.md"


def _blocks(lang: str) -> list[str]:
    """The README's fenced blocks in ``lang``, in order (the docs tests' parser)."""
    return [b.code for b in page_blocks(README) if b.lang == lang]


def test_readme_opens_with_the_two_setup_commands():
    first_block = _blocks("sh")[0]
    commands = [line.split("#")[0].strip() for line in first_block.splitlines()]
    assert commands == ["make reproduce", "make test"]


def test_quick_start_runs_and_says_what_it_claims():
    blocks = _blocks("python")
    namespace: dict[str, object] = {}
    exec(blocks[0], namespace)  # the RL use: CartPole calibrated and wrapped
    info = namespace["info"]
    assert set(info["sgr"]["evaluations"]) == {"tilt", "offset"}  # type: ignore[index]
    assert namespace["reward"] == info["reward_env"] + info["reward_sgr"]  # type: ignore[index]
    kinds = {s.predictor.kind for s in namespace["config"].sensors}  # type: ignore[attr-defined]
    assert kinds == {"linear"}  # one input per action
    exec(blocks[1], namespace)  # the generator on its own
    result = namespace["result"]
    assert result.active.tolist() == [False, True, False]  # type: ignore[attr-defined]
    assert result.as_dict()["temperature"] < 0.5  # type: ignore[attr-defined]
    assert namespace["reward"] < -0.05  # type: ignore[operator]
    exec(blocks[2], namespace)  # streaming on a copy equals batch on the original
    streamed = namespace["streamed"]
    assert streamed.n_inputs == 100  # type: ignore[attr-defined]
