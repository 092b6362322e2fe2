"""Settings of the path-learning experiment (section 4, Tables 1-2)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sgreward._validation import check_integer, check_number, config_error
from sgreward.engines import ENGINES

__all__ = ["METHODS", "PAPER_BRANCHES", "ExperimentSettings"]

#: The four reward designs of section 4.4, in the paper's order.
METHODS: tuple[str, ...] = ("Manual1", "Manual2", "PrevSGR", "PropSGR")

#: The branch actions of Tables 4-7: (square entered, move), as the paper labels them.
PAPER_BRANCHES: tuple[str, ...] = ("((3,b),up)", "((5,b),down)", "((3,f),up)", "((5,f),down)")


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

    def __post_init__(self) -> None:
        owner = "ExperimentSettings"
        check_integer(owner, "trials", self.trials, ge=1)
        check_integer(owner, "max_steps", self.max_steps, ge=1)
        check_number(owner, "alpha", self.alpha, gt=0, le=1)
        check_number(owner, "gamma", self.gamma, ge=0, le=1)
        check_number(owner, "epsilon0", self.epsilon0, ge=0, le=1)
        check_number(owner, "epsilon_decay", self.epsilon_decay, gt=0, le=1)
        check_number(owner, "q_init", self.q_init)
        check_integer(owner, "probes", self.probes, ge=1)
        if not self.seeds:
            raise config_error(owner, "seeds", "seeds must not be empty")
        for seed in self.seeds:
            check_integer(owner, "seeds", seed, ge=0)
        if len(set(self.seeds)) != len(self.seeds):
            raise config_error(owner, "seeds", f"seeds must be distinct, got {list(self.seeds)}")
        if not self.methods:
            raise config_error(owner, "methods", "methods must not be empty")
        for method in self.methods:
            if method not in METHODS:
                raise config_error(
                    owner, "methods", f"unknown method {method!r}; choose from {', '.join(METHODS)}"
                )

        if self.engine not in ENGINES:
            raise config_error(
                owner, "engine", f"engine must be one of {ENGINES}, got {self.engine!r}"
            )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        out = asdict(self)
        for key in ("seeds", "methods", "branches"):
            out[key] = list(out[key])
        return out
