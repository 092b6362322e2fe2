"""Several generators evaluated in one compiled call: the engine of a vector env.

:class:`StackedGenerators` lays the packed states of ``n`` :class:`RewardGenerator` end to
end in one set of buffers (:func:`sgreward.core.packed.stack`) and re-points each
generator at its slice, so every generator stays usable on its own (``save``, ``freeze``,
``evaluate_action``...) while one call of :func:`sgreward.core.action.evaluate_envs`
evaluates all of them. A generator whose state was replaced since (``reset``, ``load``)
is noticed, and the stack rebuilt. The numbers are those of each generator's own
``evaluate_action``, bit for bit (the same kernels on the same state).

This module is the generator's friend: it reads and sets the generator's packed state.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence

import numpy as np

from sgreward._jit import Bound
from sgreward._types import BoolArray, FloatArray, IntArray
from sgreward.core.action import evaluate_envs
from sgreward.core.generator import RewardGenerator
from sgreward.core.packed import PackedState, stack
from sgreward.core.state import scratch_width

__all__ = ["StackedGenerators"]

_PACKED, _INTEGRATION = operator.attrgetter("packed"), operator.attrgetter("integration")


class StackedGenerators:
    """``n`` generators of the same sensors, evaluated together.

    Args:
        generators: Distinct :class:`RewardGenerator` objects with the same sensor names.
    """

    def __init__(self, generators: Sequence[RewardGenerator]):
        self.generators = list(generators)
        self._parts: list[PackedState] = []
        self._stacked: PackedState | None = None
        self._scratch = np.zeros((len(self.generators), 2, 0))
        self._evaluate = Bound(evaluate_envs)  # bound afresh at every restack
        self.uncompiled = False  # set by _restack, from the generators' integrations

    @staticmethod
    def supports(generators: Sequence[object]) -> bool:
        """Whether the generators can be stacked (all of them :class:`RewardGenerator`)."""
        return all(type(g) is RewardGenerator for g in generators)

    def _current(self) -> bool:
        """Whether the stack still holds every generator's state and integration."""
        gens = self.generators
        if len(self._parts) != len(gens):
            return False  # (map and operator: C loops, 1 us for 16 generators, not 6)
        same = all(map(operator.is_, map(_PACKED, gens), self._parts))
        return same and all(map(operator.is_, map(_INTEGRATION, gens), self._integrations))

    def _restack(self) -> None:
        gens = self.generators
        self._stacked, self._parts = stack([g.state for g in gens], [g.packed for g in gens])
        for g, part in zip(gens, self._parts, strict=True):
            g.adopt_packed(part)
        rules, methods, params, kinds, reach = zip(
            *(g.kernel_constants() for g in gens), strict=True
        )
        self._integrations = [g.integration for g in gens]
        self._rules = np.stack(rules)
        self._methods = np.array(methods, dtype=np.int64)
        # an integration without a kernel is stacked: its M* comes back NaN
        self.uncompiled = bool((self._methods < 0).any())
        self._params = np.stack(params)
        self._reach = max(reach)  # scratch beyond the inputs
        self._fit_width = max(scratch_width(g.state.ipar, 0) for g in gens)  # a fit's
        self._evaluate = Bound(evaluate_envs)
        self._switches = tuple(True if any(k[j] for k in kinds) else None for j in range(3))

    def evaluate(self, blocks: FloatArray, stepped: BoolArray) -> tuple[int, FloatArray, IntArray]:
        """One action for each env where ``stepped``.

        Args:
            blocks: ``(n_envs, n_inputs, n_sensors)``, made C-contiguous float64.
            stepped: ``(n_envs,)``: which envs to evaluate.

        Returns:
            ``(refused, out, clipped)``: -1 or the first env whose block holds a refused
            input (nothing changed then; ask that generator's ``check_block`` why),
            ``out (n_envs, 1 + 2 n_sensors)`` (``M*``, ``M_E``, active flags; ``M*`` NaN
            for an integration without a kernel) and the out-of-range counts.
        """
        if not self._current():
            self._restack()
        n_envs, n_in, n_sensors = blocks.shape
        need = max(n_in + self._reach, self._fit_width)
        if self._scratch.shape[2] < need:
            self._scratch = np.zeros((n_envs, 2, need))
        out = np.empty((n_envs, 1 + 2 * n_sensors))
        clipped = np.zeros((n_envs, n_sensors), dtype=np.int64)
        assert self._stacked is not None
        blocks = np.ascontiguousarray(blocks, dtype=np.float64)  # the bound kernel's types
        stepped = np.ascontiguousarray(stepped, dtype=np.bool_)
        refused = self._evaluate.call(
            *self._stacked, self._scratch, blocks, stepped, self._rules, self._methods,
            self._params, out, clipped, *self._switches,
        )  # fmt: skip
        return int(refused), out, clipped
