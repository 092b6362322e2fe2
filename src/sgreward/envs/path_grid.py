"""The path-learning grid world of section 4 with simulated sensors (Eqs. 20-22, 29).

The robot moves one square per action on a :class:`~sgreward.envs.maps.GridMap`. Each action
takes 2 s and the sensors sample at 50 inputs/s for 1 s (Table 2), so an action yields
``inputs_per_action = 100`` inputs per sensor: the first half from the current square and the
second half from the next square (the square after the move; for a collision, the same
square). The block is returned in ``info["sensors"]``; the environment's own reward is the
external reward ``r_EX = r_step + r_goal`` of Eq. 29, to which a reward generator (SGR or a
manual design) adds its share.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Literal, NamedTuple, SupportsInt

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numpy.typing import NDArray

from sgreward._jit import jit
from sgreward._validation import check_choice, check_integer, check_number, config_error
from sgreward.envs.maps import (
    ACTION_NAMES,
    GridMap,
    Position,
    branch_label,
    default_map,
    load_map,
    square_name,
)
from sgreward.errors import InvalidActionError

__all__ = [
    "ACTION_NAMES",
    "COLLISION_DURATIONS",
    "SENSOR_NAMES",
    "TEMPERATURE_HOT",
    "TEMPERATURE_NORMAL",
    "VIBRATION_NOISE",
    "VIBRATION_PAVED",
    "VIBRATION_UNEVEN",
    "GridArrays",
    "PathGridEnv",
    "collision_levels",
    "fill_sensor_rows",
    "grid_arrays",
    "sensor_block",
]


class GridArrays(NamedTuple):
    """A map's transitions and terrain levels per state index ``row * n_cols + col``.

    Built once per map (:func:`grid_arrays`) and shared by :class:`PathGridEnv` and the
    compiled training loop (:mod:`sgreward.experiment.compiled`).

    Attributes:
        next_state: ``(n_states, 4)``: the state a move leads to (the same on a collision).
        collide: ``(n_states, 4)``: whether the move hits a wall or the edge.
        vib: ``(n_states,)``: mean vibration of the square (Eq. 20).
        temp: ``(n_states,)``: temperature of the square (Eq. 21).
    """

    next_state: NDArray[np.int64]
    collide: NDArray[np.bool_]
    vib: NDArray[np.float64]
    temp: NDArray[np.float64]


def grid_arrays(grid: GridMap) -> GridArrays:
    """The :class:`GridArrays` of ``grid`` (read-only arrays, cached per map)."""
    return _grid_arrays(grid)


@functools.cache
def _grid_arrays(grid: GridMap) -> GridArrays:
    n_states = grid.n_rows * grid.n_cols
    next_state = np.zeros((n_states, len(ACTION_NAMES)), dtype=np.int64)
    collide = np.zeros((n_states, len(ACTION_NAMES)), dtype=np.bool_)
    vib = np.zeros(n_states)
    temp = np.zeros(n_states)
    for pos in grid.free_squares():
        s = pos[0] * grid.n_cols + pos[1]
        vib[s] = VIBRATION_UNEVEN if grid.uneven(pos) else VIBRATION_PAVED
        temp[s] = TEMPERATURE_HOT if grid.hot(pos) else TEMPERATURE_NORMAL
        for a in range(len(ACTION_NAMES)):
            dst, hit = grid.transition(pos, a)
            next_state[s, a] = dst[0] * grid.n_cols + dst[1]
            collide[s, a] = hit
    for array in (next_state, collide, vib, temp):
        array.setflags(write=False)
    return GridArrays(next_state, collide, vib, temp)


SENSOR_NAMES: tuple[str, ...] = ("vibration", "temperature", "collision")
"""Column order of every sensor block."""

VIBRATION_UNEVEN = 8.0
"""Mean vibration on an uneven road (Eq. 20)."""
VIBRATION_PAVED = 2.0
"""Mean vibration on a paved road (Eq. 20)."""
VIBRATION_NOISE = 0.5
"""Amplitude of the uniform noise of Eq. 20: ``input = mean + 0.5 rand``, rand in [-1, 1]."""
TEMPERATURE_HOT = 70.0
"""Temperature of a hot square (Eq. 21)."""
TEMPERATURE_NORMAL = 20.0
"""Temperature of a normal square (Eq. 21)."""

_OWNER = "PathGridEnv"


@jit
def fill_sensor_rows(
    vib: tuple[float, float],
    temp: tuple[float, float],
    coll: tuple[float, float],
    noise: NDArray[np.float64],
    rows: NDArray[np.float64],
) -> None:
    """Eqs. 20-22 for one action, into ``rows`` of shape ``(3, n)`` (one row per sensor).

    The first ``n // 2`` inputs come from the first square, the rest from the second.

    Args:
        vib: The vibration level of each half (8 uneven, 2 paved, Eq. 20).
        temp: The temperature of each half (70 hot, 20 normal, Eq. 21).
        coll: The collision sensor's reading in each half (0 or 1, Eq. 22).
        noise: ``n`` uniform draws on [-1, 1] (``rand`` of Eq. 20).
        rows: Output, shape ``(3, n)``: vibration, temperature, collision.
    """
    n = rows.shape[1]
    half = n // 2
    for j in range(n):
        h = 0 if j < half else 1
        rows[0, j] = vib[h] + VIBRATION_NOISE * noise[j]
        rows[1, j] = temp[h]
        rows[2, j] = coll[h]


#: How long the collision sensor reads 1 when a move hits a wall: the second half of the
#: action (the half spent at the wall, as section 4.1 splits an action's inputs) or the whole
#: action (the robot pushes against the wall for its 2 s). The paper does not say.
COLLISION_DURATIONS: tuple[str, ...] = ("second_half", "whole")
CollisionDuration = Literal["second_half", "whole"]


def collision_levels(collision: bool, duration: str = "second_half") -> tuple[float, float]:
    """The collision sensor's reading in each half of an action (Eq. 22)."""
    if not collision:
        return 0.0, 0.0
    return (1.0, 1.0) if duration == "whole" else (0.0, 1.0)


def _fill_block(
    n: int,
    vib: tuple[float, float],
    temp: tuple[float, float],
    coll: tuple[float, float],
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """The block ``(n, 3)`` of :func:`fill_sensor_rows`, with ``n`` fresh noise draws."""
    rows = np.empty((len(SENSOR_NAMES), n))
    fill_sensor_rows(vib, temp, coll, rng.uniform(-1.0, 1.0, size=n), rows)
    return rows.T.copy()


def sensor_block(
    grid: GridMap,
    from_pos: Position,
    to_pos: Position,
    collision: bool,
    rng: np.random.Generator,
    inputs_per_action: int = 100,
    collision_duration: str = "second_half",
) -> NDArray[np.float64]:
    """Simulate the sensor inputs of one action (Eqs. 20-22).

    Args:
        grid: The map, for the terrain of the two squares.
        from_pos: The square the robot stands on when the action starts.
        to_pos: The square after the move (``from_pos`` again for a collision).
        collision: Whether the move hit a wall; the collision sensor then reads 1 during the
            second half of the action, or all of it (``collision_duration``; Eq. 22).
        rng: The random generator of the noise of Eq. 20 (``inputs_per_action`` uniform
            draws on [-1, 1] per call, whatever the terrain).
        inputs_per_action: Inputs per sensor; the first ``inputs_per_action // 2`` come from
            ``from_pos``, the rest from ``to_pos``.
        collision_duration: ``"second_half"`` or ``"whole"`` (:data:`COLLISION_DURATIONS`).

    Returns:
        A float64 array of shape ``(inputs_per_action, 3)`` with columns
        :data:`SENSOR_NAMES`: vibration ``8 + 0.5 rand`` (uneven) or ``2 + 0.5 rand``
        (paved), temperature 70 (hot) or 20 (normal), and collision 0 or 1.
    """
    vib = tuple(VIBRATION_UNEVEN if grid.uneven(p) else VIBRATION_PAVED for p in (from_pos, to_pos))
    temp = tuple(TEMPERATURE_HOT if grid.hot(p) else TEMPERATURE_NORMAL for p in (from_pos, to_pos))
    coll = collision_levels(collision, collision_duration)
    return _fill_block(inputs_per_action, (vib[0], vib[1]), (temp[0], temp[1]), coll, rng)


class PathGridEnv(gymnasium.Env[NDArray[np.int64], np.int64]):
    """Grid path learning with vibration, temperature and collision sensors (section 4).

    Actions are ``Discrete(4)``: 0 up, 1 down, 2 left, 3 right (:data:`ACTION_NAMES`). The
    observation is the robot's 0-based ``[row, col]`` (``MultiDiscrete([n_rows, n_cols])``,
    int64). A move into a wall or off the map leaves the robot in place and is a collision.

    The reward is ``r_EX`` of Eq. 29: ``step_reward`` per action plus ``goal_reward`` when the
    goal is reached. The episode terminates at the goal and is truncated after ``max_steps``
    actions (Table 1: 200), unless it terminated on that action. ``info`` of ``step`` holds the
    sensor block of Eqs. 20-22 (``"sensors"``, columns ``"sensor_names"``), the positions and
    squares, the move, the collision flag, the terrain of both squares, the paper's branch
    label (``"((3,b),up)"``: square entered and move) and ``"is_goal"``.

    All randomness comes from ``self.np_random``, so equal seeds give bit-identical episodes.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "human"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        map: GridMap | str | Path | None = None,
        inputs_per_action: int = 100,
        max_steps: int = 200,
        step_reward: float = -0.05,
        goal_reward: float = 1.0,
        render_mode: str | None = None,
        collision_duration: str = "second_half",
    ) -> None:
        """Create the environment.

        Args:
            map: A :class:`GridMap`, a path to a map file, or ``None`` for the packaged
                reconstruction of the paper's Fig. 2.
            inputs_per_action: Inputs per sensor and action (Table 2: 100), >= 1.
            max_steps: Actions per episode before truncation (Table 1: 200), >= 1.
            step_reward: ``r_step`` of Eq. 29 (Table 1: -0.05).
            goal_reward: ``r_goal`` of Eq. 29 (Table 1: 1).
            render_mode: ``None``, ``"ansi"`` (``render`` returns the text map) or
                ``"human"`` (``render`` prints it).
            collision_duration: How long the collision sensor reads 1 after a move into a
                wall: ``"second_half"`` of the action or the ``"whole"`` action.

        Raises:
            ConfigError: If an argument is invalid.
            MapError: If the map file is malformed.
        """
        if map is None:
            grid = default_map()
        elif isinstance(map, GridMap):
            grid = map
        elif isinstance(map, str | Path):
            grid = load_map(map)
        else:
            raise config_error(
                _OWNER, "map", f"map must be a GridMap, a path or None, got {type(map).__name__}"
            )
        self.grid: GridMap = grid
        self.inputs_per_action = check_integer(_OWNER, "inputs_per_action", inputs_per_action, ge=1)
        self.max_steps = check_integer(_OWNER, "max_steps", max_steps, ge=1)
        self.step_reward = check_number(_OWNER, "step_reward", step_reward)
        self.goal_reward = check_number(_OWNER, "goal_reward", goal_reward)
        modes = tuple(self.metadata["render_modes"])
        self.render_mode = check_choice(_OWNER, "render_mode", render_mode, modes, optional=True)
        self.collision_duration: str = check_choice(
            _OWNER, "collision_duration", collision_duration, COLLISION_DURATIONS
        )

        n_rows, n_cols = grid.shape
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.observation_space = spaces.MultiDiscrete([n_rows, n_cols], dtype=np.int64)

        # The map's arrays (shared with the compiled loop), and names for the info dict.
        free = grid.free_squares()
        self.arrays = grid_arrays(grid)
        self._names = {p: square_name(p) for p in free}
        self._labels = {(p, a): branch_label(p, a) for p in free for a in range(len(ACTION_NAMES))}

        self._pos: Position = grid.start
        self._steps = 0
        self._done = True  # step() before reset() is refused

    @property
    def position(self) -> Position:
        """The robot's current 0-based ``(row, col)``."""
        return self._pos

    @property
    def steps(self) -> int:
        """Actions taken in the current episode."""
        return self._steps

    def _obs(self) -> NDArray[np.int64]:
        return np.array(self._pos, dtype=np.int64)

    def sensor_block(
        self,
        from_pos: Position,
        to_pos: Position,
        collision: bool,
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.float64]:
        """A sensor block for a given transition without stepping (Eqs. 20-22).

        Useful to probe rewards at branch points. See :func:`sensor_block`.

        Args:
            from_pos: The square at the start of the action.
            to_pos: The square after the move (``from_pos`` for a collision).
            collision: Whether the move hit a wall.
            rng: The noise generator; defaults to ``self.np_random`` (which advances the
                environment's stream; pass your own to leave episodes unchanged).

        Returns:
            A float64 array of shape ``(inputs_per_action, 3)``, columns :data:`SENSOR_NAMES`.
        """
        gen = self.np_random if rng is None else rng
        return sensor_block(
            self.grid,
            from_pos,
            to_pos,
            collision,
            gen,
            self.inputs_per_action,
            self.collision_duration,
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.int64], dict[str, Any]]:
        """Put the robot on the start square.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium semantics).
            options: Unused.

        Returns:
            The observation and ``info`` with ``"position"``, ``"square"`` and
            ``"sensor_names"``.
        """
        super().reset(seed=seed)
        self._pos = self.grid.start
        self._steps = 0
        self._done = False
        info = {
            "position": self._pos,
            "square": self._names[self._pos],
            "sensor_names": SENSOR_NAMES,
        }
        return self._obs(), info

    def step(
        self, action: SupportsInt
    ) -> tuple[NDArray[np.int64], float, bool, bool, dict[str, Any]]:
        """Take one action, simulate its sensor inputs and return ``r_EX`` (Eqs. 20-22, 29).

        Args:
            action: 0 up, 1 down, 2 left, 3 right.

        Returns:
            ``(obs, reward, terminated, truncated, info)``; see the class docstring for info.

        Raises:
            ResetNeeded: If called before :meth:`reset` or after the episode ended.
            InvalidActionError: If the action is not in 0..3.
        """
        if self._done:
            raise ResetNeeded("PathGridEnv: call reset() before step() (the episode has ended)")
        a = int(action)
        if not 0 <= a < len(ACTION_NAMES):
            raise InvalidActionError(f"{_OWNER}: action must be in 0..3, got {action!r}")
        src = self._pos
        n_cols, arrays = self.grid.n_cols, self.arrays
        s = src[0] * n_cols + src[1]
        nxt = int(arrays.next_state[s, a])
        dst, collision = (nxt // n_cols, nxt % n_cols), bool(arrays.collide[s, a])
        block = _fill_block(
            self.inputs_per_action,
            (float(arrays.vib[s]), float(arrays.vib[nxt])),
            (float(arrays.temp[s]), float(arrays.temp[nxt])),
            collision_levels(collision, self.collision_duration),
            self.np_random,
        )
        self._pos = dst
        self._steps += 1
        is_goal = dst == self.grid.goal
        reward = self.step_reward + (self.goal_reward if is_goal else 0.0)
        terminated = is_goal
        truncated = not terminated and self._steps >= self.max_steps
        self._done = terminated or truncated
        info = {
            "sensors": block,
            "sensor_names": SENSOR_NAMES,
            "position": dst,
            "square": self._names[dst],
            "from_square": self._names[src],
            "move": ACTION_NAMES[a],
            "collision": collision,
            "terrain_from": self.grid.terrain(src),
            "terrain_to": self.grid.terrain(dst),
            "label": self._labels[(dst, a)],
            "is_goal": is_goal,
            "steps": self._steps,
        }
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, truncated, info

    def render(self) -> str | None:
        """Render the map with the robot as ``R``.

        Returns:
            The text map for ``"ansi"``; ``None`` for ``"human"`` (printed) or no mode.
        """
        if self.render_mode is None:
            return None
        text = self.grid.render(self._pos)
        if self.render_mode == "human":
            print(text, end="")
            return None
        return text
