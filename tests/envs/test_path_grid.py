"""The grid world of section 4: maps, transitions, sensors (Eqs. 20-22) and r_EX (Eq. 29)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import sgreward.envs
from sgreward.envs import (
    ACTION_NAMES,
    SENSOR_NAMES,
    GridMap,
    PathGridEnv,
    branch_label,
    default_map,
    load_map,
    parse_map,
    parse_square,
    sensor_block,
    square_name,
)
from sgreward.errors import ConfigError, MapError

UP, DOWN, LEFT, RIGHT = range(4)
IDEAL_TEXT = "4a 4b 5b 6b 6c 6d 5d 4d 4e 4f 3f 2f 2g 2h 3h 4h 4i"  # down at b, up at f
IDEAL = IDEAL_TEXT.split(" ")
# The four branch actions of Tables 4-7: (label, square stood on, action, uneven, hot).
BRANCHES = [
    ("((3,b),up)", "4b", UP, True, True),
    ("((5,b),down)", "4b", DOWN, True, False),
    ("((3,f),up)", "4f", UP, False, True),
    ("((5,f),down)", "4f", DOWN, True, True),
]


def pos(name: str) -> tuple[int, int]:
    return parse_square(name)


# --- map -----------------------------------------------------------------------------------


def test_default_map_shape_start_goal():
    grid = default_map()
    assert grid.shape == (7, 9)
    assert square_name(grid.start) == "4a"
    assert square_name(grid.goal) == "4i"
    assert grid.name == "paper"


def test_square_names_and_labels():
    assert square_name((3, 0)) == "4a"
    assert square_name((0, 25)) == "1z"
    assert square_name((0, 26)) == "1aa"
    for name in ["4a", "7i", "1aa", "12ab"]:
        assert square_name(parse_square(name)) == name
    assert branch_label((2, 1), "up") == "((3,b),up)"
    assert branch_label((4, 5), DOWN) == "((5,f),down)"
    with pytest.raises(sgreward.MapError, match="unknown move"):
        branch_label((0, 0), "jump")


def test_ideal_path_of_default_map():
    grid = default_map()
    path = grid.ideal_path()
    assert " ".join(square_name(p) for p in path) == IDEAL_TEXT
    assert len(path) - 1 == 16
    assert grid.path_of_moves(grid.ideal_actions()) == path
    # The two routes around each block have equal length; only danger decides.
    assert grid.path_danger(path) == 10


@pytest.mark.parametrize(("label", "stand", "action", "uneven", "hot"), BRANCHES)
def test_branch_terrain_matches_notes(label, stand, action, uneven, hot):
    grid = default_map()
    nxt, collision = grid.transition(pos(stand), action)
    assert not collision
    assert branch_label(nxt, action) == label
    assert grid.terrain(nxt) == {"uneven": uneven, "hot": hot}


def test_transition_walls_and_edges():
    grid = default_map()
    assert grid.transition(grid.start, LEFT) == (grid.start, True)  # off the map
    assert grid.transition(grid.start, UP) == (grid.start, True)  # wall
    assert grid.transition(grid.start, RIGHT) == (pos("4b"), False)
    assert grid.transition(grid.goal, "right") == (grid.goal, True)


def test_map_parsing_with_and_without_spaces(tmp_path: Path):
    compact = "; a comment\n\nS.Z\n#YG\n"
    spaced = "S . Z\n  # Y G  \n"
    a, b = parse_map(compact), parse_map(spaced)
    assert a.cells == b.cells == ("S.Z", "#YG")
    assert a.goal == (1, 2)
    file = tmp_path / "tiny.txt"
    file.write_text(spaced)
    grid = load_map(file)
    assert grid.name == "tiny"
    assert grid.cells == a.cells
    path = grid.ideal_path()  # two routes with one danger each; both 3 moves
    assert len(path) == 4
    assert grid.path_danger(path) == 1


def bad_map(tmp_path: Path, text: str) -> str:
    file = tmp_path / "bad.txt"
    file.write_text(text)
    with pytest.raises(MapError) as info:
        load_map(file)
    message = str(info.value)
    assert message.startswith(f"{file}:"), message
    return message[len(str(file)) :]


@pytest.mark.parametrize(
    ("text", "where", "pattern"),
    [
        ("S.#\n.Q.\n..G\n", ":2:2:", r"unknown cell 'Q'; allowed: # S G \. X Y Z W"),
        ("; c\nS . #\n. .\n. . G\n", ":3:4:", r"row has 2 cells, expected 3 .*line 2"),
        ("S..\n....\n..G\n", ":2:4:", r"row has 4 cells, expected 3"),
        ("...\n..G\n", ":1:1:", r"no start 'S'"),
        ("S..\n...\n", ":1:1:", r"no goal 'G'"),
        ("S.S\n..G\n", ":1:3:", r"more than one start 'S': 1c and 1a"),
        ("S.G\n..G\n", ":2:3:", r"more than one goal 'G'"),
        ("S.#..\n..#.G\n", ":2:5:", r"goal 2e is unreachable from start 1a"),
        ("; only comments\n\n", ":1:1:", r"no rows"),
    ],
)
def test_map_errors_name_file_line_column(tmp_path: Path, text: str, where: str, pattern: str):
    message = bad_map(tmp_path, text)
    assert message.startswith(where), message
    assert re.search(pattern, message), message


def test_map_error_is_value_error_and_missing_file(tmp_path: Path):
    with pytest.raises(sgreward.MapError, match="cannot read map file"):
        load_map(tmp_path / "missing.txt")
    with pytest.raises(MapError, match="not an 'S' cell"):
        GridMap(cells=("S.G",), start=(0, 1), goal=(0, 2))


# --- environment ---------------------------------------------------------------------------


def test_check_env_class_and_registered():
    # A bare instance has no spec, so the checker can only note that it skips other modes.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(PathGridEnv())
        check_env(PathGridEnv(render_mode="ansi"))
    assert all("not having a spec" in str(w.message) for w in caught), [
        str(w.message) for w in caught
    ]
    assert sgreward.envs.ENV_ID in gymnasium.registry
    env = gymnasium.make("sgreward/PathGrid-v0", render_mode="ansi")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.int64
    assert env.observation_space.contains(obs)
    assert info["square"] == "4a"


def test_reset_and_spaces():
    env = PathGridEnv()
    assert env.action_space == gymnasium.spaces.Discrete(4)
    assert ACTION_NAMES == ("up", "down", "left", "right")
    obs, info = env.reset(seed=0)
    assert obs.tolist() == [3, 0]
    assert info["position"] == (3, 0)
    assert info["square"] == "4a"


def test_sensor_block_halves_and_ranges():
    env = PathGridEnv()
    env.reset(seed=7)
    env.step(RIGHT)  # 4a -> 4b
    _, _, _, _, info = env.step(UP)  # 4b (paved, normal) -> 3b (uneven, hot)
    block = info["sensors"]
    assert block.shape == (100, 3)
    assert block.dtype == np.float64
    assert info["sensor_names"] == SENSOR_NAMES == ("vibration", "temperature", "collision")
    assert info["label"] == "((3,b),up)"
    assert info["from_square"] == "4b"
    assert info["square"] == "3b"
    assert info["terrain_from"] == {"uneven": False, "hot": False}
    assert info["terrain_to"] == {"uneven": True, "hot": True}
    first, second = block[:50], block[50:]
    assert np.all((first[:, 0] >= 1.5) & (first[:, 0] <= 2.5))
    assert np.all((second[:, 0] >= 7.5) & (second[:, 0] <= 8.5))
    assert np.all(first[:, 1] == 20.0)
    assert np.all(second[:, 1] == 70.0)
    assert np.all(block[:, 2] == 0.0)
    assert not info["collision"]
    # noise really varies (Eq. 20), not a constant offset
    assert np.ptp(block[:, 0][:50]) > 0.5


def test_collision_only_in_second_half_of_wall_move():
    env = PathGridEnv()
    env.reset(seed=1)
    obs, reward, _, _, info = env.step(UP)  # 4a -> wall at 3a
    assert info["collision"] is True
    assert obs.tolist() == [3, 0]
    assert info["label"] == "((4,a),up)"
    block = info["sensors"]
    assert np.all(block[:50, 2] == 0.0)
    assert np.all(block[50:, 2] == 1.0)
    assert np.all(block[:, 1] == 20.0)
    assert reward == pytest.approx(-0.05)


def test_probe_sensor_block_and_odd_inputs():
    grid = default_map()
    rng = np.random.default_rng(0)
    block = sensor_block(grid, pos("4f"), pos("5f"), False, rng, inputs_per_action=7)
    assert block.shape == (7, 3)
    assert np.all(block[:3, 1] == 20.0)  # first 7 // 2 inputs from the current square
    assert np.all(block[3:, 1] == 70.0)
    assert np.all((block[3:, 0] >= 7.5) & (block[3:, 0] <= 8.5))
    env = PathGridEnv()
    env.reset(seed=0)
    a = env.sensor_block(pos("4b"), pos("5b"), False, np.random.default_rng(5))
    b = sensor_block(grid, pos("4b"), pos("5b"), False, np.random.default_rng(5))
    assert np.array_equal(a, b)
    assert np.all(a[50:, 1] == 20.0)
    assert np.all((a[50:, 0] >= 7.5) & (a[50:, 0] <= 8.5))


def run(env: PathGridEnv, seed: int, actions: list[int]) -> list[tuple[object, ...]]:
    out: list[tuple[object, ...]] = []
    obs, _ = env.reset(seed=seed)
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.tobytes(), r, term, trunc, info["sensors"].tobytes()))
        if term or trunc:
            obs, _ = env.reset()
    return out


def test_same_seed_bit_identical():
    actions = np.random.default_rng(2).integers(0, 4, 300).tolist()
    a = run(PathGridEnv(), 42, actions)
    b = run(PathGridEnv(), 42, actions)
    assert a == b
    c = run(PathGridEnv(), 43, actions)
    assert [x[4] for x in a] != [x[4] for x in c]


def test_truncation_at_max_steps():
    env = PathGridEnv(max_steps=5)
    env.reset(seed=0)
    flags = [env.step(UP)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(UP)
    env.reset()
    assert env.steps == 0


def test_goal_reward_and_termination_along_ideal_path():
    env = PathGridEnv()
    env.reset(seed=0)
    actions = env.grid.ideal_actions()
    rewards = []
    for i, a in enumerate(actions):
        _, r, term, trunc, info = env.step(a)
        rewards.append(r)
        assert term == (i == len(actions) - 1)
        assert not trunc
        assert info["square"] == IDEAL[i + 1]
    assert info["is_goal"]
    assert rewards[:-1] == [pytest.approx(-0.05)] * 15
    assert rewards[-1] == pytest.approx(0.95)  # Eq. 29: r_step + r_goal


def test_render_ansi_and_custom_map(tmp_path: Path):
    file = tmp_path / "m.txt"
    file.write_text("S . G\n")
    env = PathGridEnv(map=str(file), render_mode="ansi", step_reward=-1.0, goal_reward=3.0)
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str)
    assert "R . G" in text
    env.step(RIGHT)
    _, r, term, _, _ = env.step(RIGHT)
    assert term
    assert r == 2.0
    assert PathGridEnv(map=default_map()).grid is default_map()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"inputs_per_action": 0}, "inputs_per_action"),
        ({"inputs_per_action": 2.5}, "inputs_per_action"),
        ({"max_steps": 0}, "max_steps"),
        ({"step_reward": float("nan")}, "step_reward"),
        ({"goal_reward": "1"}, "goal_reward"),
        ({"render_mode": "rgb_array"}, "render_mode"),
        ({"map": 3}, "map"),
    ],
)
def test_constructor_validation(kwargs, field):
    with pytest.raises(ConfigError, match=field) as info:
        PathGridEnv(**kwargs)
    assert info.value.field == field


def test_invalid_action():
    env = PathGridEnv()
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(sgreward.errors.InvalidActionError, match=r"action must be in 0\.\.3"):
        env.step(4)


@settings(max_examples=60, deadline=None)
@given(
    actions=st.lists(st.integers(min_value=0, max_value=3), max_size=120),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_actions_stay_on_free_squares(actions: list[int], seed: int):
    env = PathGridEnv(max_steps=1000)
    obs, _ = env.reset(seed=seed)
    grid = env.grid
    for a in actions:
        before = env.position
        obs, _, term, _, info = env.step(a)
        here = (int(obs[0]), int(obs[1]))
        assert env.observation_space.contains(obs)
        assert not grid.is_wall(here)
        assert here == info["position"] == grid.transition(before, a)[0]
        assert info["collision"] == (here == before)
        assert abs(here[0] - before[0]) + abs(here[1] - before[1]) <= 1
        if term:
            break
