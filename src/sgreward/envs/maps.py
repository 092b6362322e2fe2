"""Grid maps for the path-learning experiment of section 4 (Fig. 2 of the paper).

A map is a text file, one line per row, top row first. Rows are numbered from 1 at the top
and columns lettered from ``a`` at the left, as in the paper's labels (the default map's start
is square ``4a``). Positions inside the code are 0-based ``(row, col)`` tuples, so ``4a`` is
``(3, 0)``.

File format:

* every non-blank character of a line is one cell; spaces and tabs between cells are ignored,
  so ``S . # G`` and ``S.#G`` are the same row;
* blank lines and lines whose first non-blank character is ``;`` are comments;
* all rows must have the same number of cells; the map edge acts as a wall;
* exactly one start ``S`` and one goal ``G``; the goal must be reachable from the start.

Cells (the terrain drives the sensors of Eqs. 20-21): ``#`` wall; ``S`` start and ``G`` goal
(both paved, normal temperature); ``.`` paved, normal; ``Z`` uneven; ``Y`` hot (high
temperature); ``X`` and ``W`` uneven and hot (same terrain; the notes use both letters for the
two blocks of Fig. 2).

Every problem raises :class:`~sgreward.errors.MapError` with ``file:line:column``.
"""

from __future__ import annotations

import heapq
import re
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from itertools import pairwise
from pathlib import Path

from sgreward._validation import decode_text
from sgreward.errors import MapError

__all__ = [
    "ACTION_NAMES",
    "CELL_TERRAIN",
    "MAP_NAMES",
    "MOVES",
    "WALL",
    "GridMap",
    "Position",
    "branch_label",
    "column_letters",
    "default_map",
    "load_map",
    "named_map",
    "parse_branch_label",
    "parse_map",
    "parse_square",
    "resolve_map",
    "square_name",
]

Position = tuple[int, int]

ACTION_NAMES: tuple[str, ...] = ("up", "down", "left", "right")
"""Names of the four actions, indexed by the action number."""

MOVES: tuple[Position, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
"""Row/column offsets of the four actions, in the order of :data:`ACTION_NAMES`."""

WALL = "#"
CELL_TERRAIN: dict[str, tuple[bool, bool]] = {
    "S": (False, False),
    "G": (False, False),
    ".": (False, False),
    "X": (True, True),
    "Y": (False, True),
    "Z": (True, False),
    "W": (True, True),
}
"""``(uneven, hot)`` of every non-wall cell character."""

_ALLOWED = " ".join([WALL, *CELL_TERRAIN])


def column_letters(col: int) -> str:
    """Letters of a 0-based column: ``a``..``z``, then ``aa``, ``ab``... (bijective base 26)."""
    if col < 0:
        raise MapError(f"column must be >= 0, got {col}")
    letters = ""
    n = col + 1
    while n:
        n, rem = divmod(n - 1, 26)
        letters = chr(ord("a") + rem) + letters
    return letters


def square_name(pos: Position) -> str:
    """The paper's name of a 0-based position: ``square_name((3, 0)) == "4a"``."""
    row, col = pos
    if row < 0:
        raise MapError(f"row must be >= 0, got {row}")
    return f"{row + 1}{column_letters(col)}"


def parse_square(name: str) -> Position:
    """Inverse of :func:`square_name`: ``parse_square("4a") == (3, 0)``."""
    digits = name.rstrip("abcdefghijklmnopqrstuvwxyz")
    letters = name[len(digits) :]
    if not digits.isdigit() or not letters or int(digits) < 1:
        raise MapError(f"not a square name like '4a': {name!r}")
    col = 0
    for ch in letters:
        col = col * 26 + (ord(ch) - ord("a") + 1)
    return int(digits) - 1, col - 1


def _move_name(move: int | str) -> str:
    if isinstance(move, str):
        if move not in ACTION_NAMES:
            raise MapError(f"unknown move {move!r}; expected one of {ACTION_NAMES}")
        return move
    if not 0 <= move < len(ACTION_NAMES):
        raise MapError(f"action must be in 0..{len(ACTION_NAMES) - 1}, got {move}")
    return ACTION_NAMES[move]


def _action_index(action: int | str) -> int:
    return ACTION_NAMES.index(_move_name(action))


_LABEL = re.compile(r"^\(\(\s*(\d+)\s*,\s*([a-z]+)\s*\)\s*,\s*([a-z]+)\s*\)$")


def parse_branch_label(label: str) -> tuple[Position, int]:
    """Inverse of :func:`branch_label`: ``"((3,b),up)"`` -> ``((2, 1), 0)`` (square, action).

    Raises:
        MapError: If the label is not of the form ``((ROW,COLUMN),MOVE)``.
    """
    match = _LABEL.match(label.strip())
    if match is None:
        raise MapError(f"not a label like '((3,b),up)': {label!r}")
    square = parse_square(match.group(1) + match.group(2))
    return square, _action_index(match.group(3))


def branch_label(pos: Position, move: int | str) -> str:
    """The paper's label of an action: the square entered and the move that enters it.

    Example: ``branch_label((2, 1), "up") == "((3,b),up)"``.
    """
    row, col = pos
    return f"(({row + 1},{column_letters(col)}),{_move_name(move)})"


@dataclass(frozen=True)
class GridMap:
    """An immutable, validated grid map.

    Attributes:
        cells: The rows, top first; each row is a string of cell characters (no spaces).
        start: 0-based position of ``S``.
        goal: 0-based position of ``G``.
        name: A short name (the file's stem for files).
        source: Where the map came from (a path or ``"<string>"``), used in messages.
    """

    cells: tuple[str, ...]
    start: Position
    goal: Position
    name: str = "map"
    source: str = "<string>"

    def __post_init__(self) -> None:
        if not self.cells or not self.cells[0]:
            raise MapError(f"{self.source}: map has no cells")
        width = len(self.cells[0])
        for i, row in enumerate(self.cells):
            if len(row) != width:
                raise MapError(f"{self.source}: row {i + 1} has {len(row)} cells, expected {width}")
            for j, ch in enumerate(row):
                if ch != WALL and ch not in CELL_TERRAIN:
                    raise MapError(f"{self.source}: unknown cell {ch!r} at {square_name((i, j))}")
        for what, pos, ch in (("start", self.start, "S"), ("goal", self.goal, "G")):
            if not self.in_bounds(pos) or self.cells[pos[0]][pos[1]] != ch:
                raise MapError(f"{self.source}: {what} {pos} is not an {ch!r} cell")

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return len(self.cells)

    @property
    def n_cols(self) -> int:
        """Number of columns."""
        return len(self.cells[0])

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)``."""
        return self.n_rows, self.n_cols

    def in_bounds(self, pos: Position) -> bool:
        """Whether ``pos`` lies on the map."""
        return 0 <= pos[0] < len(self.cells) and 0 <= pos[1] < len(self.cells[0])

    def cell(self, pos: Position) -> str:
        """The cell character at ``pos``; off-map positions read as walls."""
        return self.cells[pos[0]][pos[1]] if self.in_bounds(pos) else WALL

    def is_wall(self, pos: Position) -> bool:
        """Whether ``pos`` is a wall or off the map."""
        return self.cell(pos) == WALL

    def uneven(self, pos: Position) -> bool:
        """Whether the square is an uneven road (vibration 8 +- 0.5, Eq. 20)."""
        return CELL_TERRAIN.get(self.cell(pos), (False, False))[0]

    def hot(self, pos: Position) -> bool:
        """Whether the square is hot (temperature 70, Eq. 21)."""
        return CELL_TERRAIN.get(self.cell(pos), (False, False))[1]

    def terrain(self, pos: Position) -> dict[str, bool]:
        """``{"uneven": bool, "hot": bool}`` of a square."""
        return {"uneven": self.uneven(pos), "hot": self.hot(pos)}

    def danger(self, pos: Position) -> int:
        """Number of danger attributes of a square (uneven counts 1, hot counts 1)."""
        return int(self.uneven(pos)) + int(self.hot(pos))

    def free_squares(self) -> list[Position]:
        """All non-wall positions, row by row."""
        rows = enumerate(self.cells)
        return [(i, j) for i, row in rows for j, ch in enumerate(row) if ch != WALL]

    def transition(self, pos: Position, action: int | str) -> tuple[Position, bool]:
        """Where an action from ``pos`` leads: ``(next_pos, collision)``.

        A move into a wall or off the map leaves the robot at ``pos`` and is a collision.
        """
        dr, dc = MOVES[_action_index(action)]
        nxt = (pos[0] + dr, pos[1] + dc)
        if self.is_wall(nxt):
            return pos, True
        return nxt, False

    def path_of_moves(
        self, actions: Iterable[int | str], start: Position | None = None
    ) -> list[Position]:
        """Positions visited by a sequence of actions, starting position included."""
        pos = self.start if start is None else start
        path = [pos]
        for action in actions:
            pos, _ = self.transition(pos, action)
            path.append(pos)
        return path

    def moves_of_path(self, path: Sequence[Position]) -> list[int]:
        """The actions that walk ``path`` (consecutive positions must be neighbours)."""
        actions = []
        for a, b in pairwise(path):
            offset = (b[0] - a[0], b[1] - a[1])
            if offset not in MOVES or self.is_wall(b):
                raise MapError(f"{square_name(a)} -> {square_name(b)} is not a legal move")
            actions.append(MOVES.index(offset))
        return actions

    def path_danger(self, path: Sequence[Position]) -> int:
        """Total danger of the squares entered along ``path`` (the first is not entered)."""
        return sum(self.danger(p) for p in path[1:])

    def ideal_path(self) -> list[Position]:
        """The least dangerous path from start to goal, shortest among those.

        Dijkstra with the lexicographic cost (danger of the squares entered, moves); ties
        are broken by action order, so the result is deterministic. For the default map
        this is the 16-move path down at column b and up at column f.
        """
        best: dict[Position, tuple[int, int]] = {self.start: (0, 0)}
        parent: dict[Position, Position] = {}
        heap: list[tuple[int, int, Position]] = [(0, 0, self.start)]
        while heap:
            danger, length, pos = heapq.heappop(heap)
            if (danger, length) > best[pos]:
                continue
            if pos == self.goal:
                break
            for action in range(len(MOVES)):
                nxt, collision = self.transition(pos, action)
                if collision:
                    continue
                cost = (danger + self.danger(nxt), length + 1)
                if nxt not in best or cost < best[nxt]:
                    best[nxt] = cost
                    parent[nxt] = pos
                    heapq.heappush(heap, (*cost, nxt))
        path = [self.goal]
        while path[-1] != self.start:
            path.append(parent[path[-1]])
        return path[::-1]

    def ideal_actions(self) -> list[int]:
        """The actions of :meth:`ideal_path`."""
        return self.moves_of_path(self.ideal_path())

    def reachable(self, origin: Position | None = None) -> set[Position]:
        """Non-wall squares reachable from ``origin`` (default: the start), by BFS."""
        origin = self.start if origin is None else origin
        seen = {origin}
        queue = deque([origin])
        while queue:
            pos = queue.popleft()
            for dr, dc in MOVES:
                nxt = (pos[0] + dr, pos[1] + dc)
                if nxt not in seen and not self.is_wall(nxt):
                    seen.add(nxt)
                    queue.append(nxt)
        return seen

    def render(self, robot: Position | None = None, marker: str = "R") -> str:
        """The map as text with row numbers and column letters, the robot as ``marker``."""
        header = "   " + " ".join(column_letters(j) for j in range(self.n_cols))
        lines = [header]
        for i, row in enumerate(self.cells):
            cells = [marker if (i, j) == robot else ch for j, ch in enumerate(row)]
            lines.append(f"{i + 1:>2} " + " ".join(cells))
        return "\n".join(lines) + "\n"


def parse_map(text: str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse and validate a map in the format of the module docstring.

    Args:
        text: The map text.
        source: The file name used in error messages.
        name: The map's name; defaults to the stem of ``source``.

    Returns:
        The validated map.

    Raises:
        MapError: On an unknown cell, ragged rows, a missing or repeated start or goal, or
            an unreachable goal; the message starts with ``source:line:column:``.
    """
    rows: list[str] = []
    places: list[list[tuple[int, int]]] = []  # (line, column) of every cell, 1-based
    found: dict[str, list[tuple[Position, int, int]]] = {"S": [], "G": []}
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith(";"):
            continue
        row_chars: list[str] = []
        row_places: list[tuple[int, int]] = []
        for colno, ch in enumerate(line, start=1):
            if ch in " \t\r\f\v":
                continue
            if ch != WALL and ch not in CELL_TERRAIN:
                raise MapError(
                    f"{source}:{lineno}:{colno}: unknown cell {ch!r}; allowed: {_ALLOWED}"
                )
            if ch in found:
                found[ch].append(((len(rows), len(row_chars)), lineno, colno))
            row_chars.append(ch)
            row_places.append((lineno, colno))
        if rows and len(row_chars) != len(rows[0]):
            first_line = places[0][0][0]
            width = len(rows[0])
            # Point at the first extra cell, or just past the last cell of a short row.
            col = row_places[width][1] if len(row_chars) > width else len(line.rstrip()) + 1
            raise MapError(
                f"{source}:{lineno}:{col}: row has {len(row_chars)} cells, expected "
                f"{len(rows[0])} (the width of the first row, line {first_line})"
            )
        rows.append("".join(row_chars))
        places.append(row_places)
    if not rows:
        raise MapError(f"{source}:1:1: map has no rows (only blank or comment lines)")
    ends: dict[str, Position] = {}
    for ch, what in (("S", "start"), ("G", "goal")):
        hits = found[ch]
        if not hits:
            raise MapError(f"{source}:1:1: no {what} {ch!r} in the map")
        if len(hits) > 1:
            (p0, l0, c0), (p1, l1, c1) = hits[0], hits[1]
            raise MapError(
                f"{source}:{l1}:{c1}: more than one {what} {ch!r}: {square_name(p1)} "
                f"and {square_name(p0)} (line {l0}, column {c0})"
            )
        ends[ch] = hits[0][0]
    grid = GridMap(
        cells=tuple(rows),
        start=ends["S"],
        goal=ends["G"],
        name=Path(source).stem if name is None else name,
        source=source,
    )
    if grid.goal not in grid.reachable():
        _, gl, gc = found["G"][0]
        raise MapError(
            f"{source}:{gl}:{gc}: goal {square_name(grid.goal)} is unreachable from start "
            f"{square_name(grid.start)}"
        )
    return grid


def load_map(path: str | Path) -> GridMap:
    """Read and validate a map file (see the module docstring for the format).

    Raises:
        MapError: If the file cannot be read, is not UTF-8 (a byte-order mark is fine) or
            is malformed.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{path}:1:1: cannot read map file: {exc.strerror or exc}") from None
    try:
        text = decode_text(raw)
    except ValueError as exc:
        raise MapError(f"{path}: {exc}") from None
    return parse_map(text, source=str(path), name=path.stem)


#: The maps shipped with the package (``envs/maps/NAME.txt``): the reconstruction of the
#: reading notes (``paper``, the default), its table-consistent extreme with only the four
#: entered branch squares dangerous (``branch-only``), and the minimal map of the reading
#: that a label names the square where the action starts (``minimal``).
MAP_NAMES: tuple[str, ...] = (
    "paper",
    "branch-only",
    "minimal",
    "detours-paved",
    "detours-uneven",
    "detours-hot",
    "detours-both",
)

#: The squares of the four detours that the tables do not fix (under the ``start`` reading
#: they fix 2b, 3b, 5b, 6b, 2f, 3f, 5f and 6f): the ``detours-*`` maps give them one kind.
OPEN_DETOUR_SQUARES: tuple[str, ...] = (
    "2c", "2d", "3d", "6c", "6d", "5d", "2g", "2h", "3h", "6g", "6h", "5h",
)  # fmt: skip
_DETOUR_CELLS = {"paved": ".", "uneven": "Z", "hot": "Y", "both": "X"}


@cache
def named_map(name: str) -> GridMap:
    """A packaged map by name (:data:`MAP_NAMES`).

    Raises:
        MapError: If there is no such map.
    """
    if name not in MAP_NAMES:
        raise MapError(f"no packaged map {name!r}; choose one of {', '.join(MAP_NAMES)}")
    if name.startswith("detours-"):
        return _detour_map(name)
    text = resources.files("sgreward.envs").joinpath(f"maps/{name}.txt").read_text("utf-8")
    return parse_map(text, source=f"sgreward/envs/maps/{name}.txt", name=name)


def _detour_map(name: str) -> GridMap:
    """The ``paper`` map with :data:`OPEN_DETOUR_SQUARES` all of one kind (``detours-KIND``).

    ``detours-paved`` is the ``minimal`` map; the others make every open detour square
    uneven, hot, or both, beside the eight squares the tables fix.
    """
    cell = _DETOUR_CELLS[name.removeprefix("detours-")]
    paper = named_map("paper")
    rows = [list(row) for row in paper.cells]
    for square in OPEN_DETOUR_SQUARES:
        r, c = parse_square(square)
        rows[r][c] = cell
    text = "\n".join(" ".join(row) for row in rows)
    return parse_map(text, source=f"sgreward.envs.maps:{name}", name=name)


def default_map() -> GridMap:
    """The packaged reconstruction of the paper's Fig. 2 map (``maps/paper.txt``)."""
    return named_map("paper")


def resolve_map(name_or_path: str | Path) -> GridMap:
    """A packaged map (a name of :data:`MAP_NAMES`) or a map file.

    Raises:
        MapError: If the name is unknown and no such file can be read, or the file is
            malformed.
    """
    if isinstance(name_or_path, str) and name_or_path in MAP_NAMES:
        return named_map(name_or_path)
    return load_map(name_or_path)
