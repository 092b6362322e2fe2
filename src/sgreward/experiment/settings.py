"""Settings of the path-learning experiment (section 4, Tables 1-2).

A config file holds both the SGR config and, in its ``[experiment]`` table, the
:class:`Interpretation` of what the paper leaves open; :func:`experiment_config` reads the
file once and returns both. The table's fields are declared in
:data:`sgreward.registry.READINGS` and validated here only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sgreward._toml import dumps
from sgreward._validation import check_choice, check_integer, check_number, config_error
from sgreward.engines import ENGINES
from sgreward.errors import ConfigError
from sgreward.registry import EXPERIMENT_TABLE, READINGS, reading_choices

if TYPE_CHECKING:
    from sgreward.config import SGRConfig

__all__ = [
    "METHODS",
    "PAPER_BRANCHES",
    "TRUNCATIONS",
    "ExperimentSettings",
    "Interpretation",
    "experiment_config",
    "load_readings",
    "readings_from_dict",
    "readings_to_dict",
    "readings_toml",
]

#: The four reward designs of section 4.4, in the paper's order.
METHODS: tuple[str, ...] = ("Manual1", "Manual2", "PrevSGR", "PropSGR")

#: The branch actions of Tables 4-7: (square entered, move), as the paper labels them.
PAPER_BRANCHES: tuple[str, ...] = ("((3,b),up)", "((5,b),down)", "((3,f),up)", "((5,f),down)")


@dataclass(frozen=True)
class Interpretation:
    """How the experiment reads what the paper leaves open (the ``[experiment]`` table).

    The SGR-side readings live in the SGR config: ``gamma_e`` (Eq. 12), Eq. 3's
    ``delta_update`` and ``delta_scope``, the predictor's fields. The field defaults are the
    package's default readings, those of the shipped ``configs/paper.toml`` (a test keeps
    them equal; docs: "How we read the paper").

    Attributes:
        label: Where a tabulated action ``((r,c), move)`` starts: ``"entered"``, the move
            enters ``(r,c)``; ``"start"``, the move is made from ``(r,c)``.
        collision: How long the collision sensor reads 1 after a move into a wall:
            ``"second_half"`` of the action or the ``"whole"`` action.
        probe: When the tables' values are measured: ``"final_state"``, probes from
            copies of the final state; ``"last_trials"``, what the agent received the last
            times it took each branch action.
        map: A packaged map (:data:`~sgreward.envs.maps.MAP_NAMES`: ``paper``,
            ``branch-only``, ``minimal`` and the ``detours-*`` family) or a map file.
        truncation: What the 200-action limit is to Q-learning: ``"bootstrap"`` (a time
            limit; Eq. 18 bootstraps from the last state) or ``"terminal"`` (the trial's end,
            no bootstrap, as the goal).
    """

    label: str = "start"
    collision: str = "second_half"
    probe: str = "last_trials"
    map: str = "detours-paved"
    truncation: str = "terminal"

    def __post_init__(self) -> None:
        for name in _READING_FIELDS:
            choices = reading_choices(name)
            if choices is not None:
                check_choice("Interpretation", name, getattr(self, name), choices)
        if not isinstance(self.map, str) or not self.map.strip():
            raise config_error(
                "Interpretation", "map", f"map must be a map name or file, got {self.map!r}"
            )


_READING_FIELDS = tuple(READINGS)
assert tuple(f.name for f in fields(Interpretation)) == _READING_FIELDS, "registry.READINGS"
#: What the trial's action limit is to Q-learning (:attr:`Interpretation.truncation`).
TRUNCATIONS: tuple[str, ...] = ("bootstrap", "terminal")


def readings_from_dict(data: object) -> Interpretation:
    """Validate an ``[experiment]`` table (absent fields take the defaults).

    Raises:
        ConfigError: On an unknown field or value, naming it.
    """
    if data is None:
        return Interpretation()
    if not isinstance(data, Mapping):
        raise config_error("experiment", "experiment", "[experiment] must be a table")
    for key in data:
        if key not in _READING_FIELDS:
            raise config_error(
                "experiment",
                key,
                f"unknown field {key!r} (allowed: {', '.join(_READING_FIELDS)})",
            )
    return Interpretation(**dict(data))


def _readings_in(path: str | Path, table: object) -> Interpretation:
    try:
        return readings_from_dict(table)
    except ConfigError as exc:
        raise ConfigError(
            f"{path}: experiment: {exc.detail}", file=str(path), field=exc.field
        ) from None


def load_readings(path: str | Path) -> Interpretation:
    """The ``[experiment]`` table of a config file (defaults where it has none).

    Raises:
        ConfigError: If the file cannot be read or the table is invalid, naming the file.
    """
    return experiment_config(path)[1]


def experiment_config(path: str | Path | None = None) -> tuple[SGRConfig, Interpretation]:
    """The SGR config and the readings of a config file (None: ``configs/paper.toml``).

    The file is read and parsed once (:func:`sgreward.config.read_toml`); its SGR tables
    are validated by :func:`sgreward.config.config_from_dict`, its ``[experiment]`` table
    by :func:`readings_from_dict`.

    Returns:
        ``(SGRConfig, Interpretation)``.

    Raises:
        ConfigError: As :func:`sgreward.config.load_config` and :func:`load_readings`.
    """
    from importlib import resources

    if path is not None:
        return _parse_once(Path(path))
    ref = resources.files("sgreward").joinpath("configs", "paper.toml")
    with resources.as_file(ref) as packaged:
        return _parse_once(packaged)


def _parse_once(path: Path) -> tuple[SGRConfig, Interpretation]:
    from sgreward.config import config_in_file, read_toml, split_document

    data = read_toml(path)
    _, table = split_document(data)
    return config_in_file(data, path), _readings_in(path, table)


def readings_to_dict(readings: Interpretation) -> dict[str, Any]:
    """The ``[experiment]`` table of ``readings`` as a TOML document."""
    return {EXPERIMENT_TABLE: {name: str(getattr(readings, name)) for name in _READING_FIELDS}}


def readings_toml(readings: Interpretation) -> str:
    """The ``[experiment]`` table of ``readings``, as :func:`readings_from_dict` reads it."""
    return dumps(readings_to_dict(readings))


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything that defines a reproduction run except the SGR config and the map.

    Attributes:
        trials: Trials per run (Table 1: 1000).
        max_steps: Actions after which a trial ends (Table 1: 200).
        alpha: Q-learning rate (Table 1: 0.3).
        gamma: Q-learning discount (Table 1: 0.99).
        epsilon0: Eq. 19's initial exploration rate (0.5).
        epsilon_decay: Eq. 19's decay per trial (0.99).
        q_init: Initial Q value (not given; choice: 0).
        probes: Probes per branch action after learning (choice: 20).
        seeds: The seeds, one independent run per method and seed.
        methods: The reward designs to run (subset of :data:`METHODS`).
        branches: Branch labels to probe, e.g. ``"((3,b),up)"``.
        engine: ``"fast"`` or ``"reference"`` (see :func:`sgreward.make_generator`).
        readings: How the experiment reads what the paper leaves open.
    """

    trials: int = 1000
    max_steps: int = 200
    alpha: float = 0.3
    gamma: float = 0.99
    epsilon0: float = 0.5
    epsilon_decay: float = 0.99
    q_init: float = 0.0
    probes: int = 20
    seeds: tuple[int, ...] = tuple(range(10))
    methods: tuple[str, ...] = METHODS
    branches: tuple[str, ...] = field(default=PAPER_BRANCHES)
    engine: str = "fast"
    readings: Interpretation = field(default_factory=Interpretation)

    def __post_init__(self) -> None:
        owner = "ExperimentSettings"
        check_integer(owner, "trials", self.trials, ge=1, le=10**6, why="a run's length")
        check_integer(owner, "max_steps", self.max_steps, ge=1, le=10**6, why="a trial's length")
        check_number(owner, "alpha", self.alpha, gt=0, le=1)
        check_number(owner, "gamma", self.gamma, ge=0, le=1)
        check_number(owner, "epsilon0", self.epsilon0, ge=0, le=1)
        check_number(owner, "epsilon_decay", self.epsilon_decay, gt=0, le=1)
        check_number(owner, "q_init", self.q_init, ge=-1e6, le=1e6, why="Q's initial value")
        check_integer(owner, "probes", self.probes, ge=1, le=10**4, why="probes per branch")
        if not self.seeds:
            raise config_error(owner, "seeds", "seeds must not be empty")
        for seed in self.seeds:
            check_integer(owner, "seeds", seed, ge=0, le=2**63 - 1, why="a NumPy seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise config_error(owner, "seeds", f"seeds must be distinct, got {list(self.seeds)}")
        if not self.methods:
            raise config_error(owner, "methods", "methods must not be empty")
        for method in self.methods:
            check_choice(owner, "methods", method, METHODS)
        if not isinstance(self.readings, Interpretation):
            raise config_error(owner, "readings", "readings must be an Interpretation")
        check_choice(owner, "engine", self.engine, ENGINES)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        out = asdict(self)
        for key in ("seeds", "methods", "branches"):
            out[key] = list(out[key])
        return out
