"""The README's code runs as printed, and opens with the two set-up commands."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_opens_with_the_two_setup_commands():
    first_block = re.search(r"```sh\n(.*?)```", README.read_text(), flags=re.S)
    assert first_block is not None
    commands = [line.split("#")[0].strip() for line in first_block.group(1).splitlines()]
    assert commands == ["make reproduce", "make test"]


def test_quick_start_runs_and_says_what_it_claims():
    blocks = _python_blocks()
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
