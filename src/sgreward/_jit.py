"""numba compilation of the package's kernels, with an on-disk cache that cannot go stale.

Every compiled function of the package is decorated with :func:`jit`
(``numba.njit(nogil=True)`` with caching). numba keys a cached function on its own source
file and bytecode only, so a kernel that calls a kernel of another module would keep
running the old callee after that module changed (reproduced: editing Eq. 12 left the
compiled experiment loop on the old equation). :func:`jit` adds a hash of the sources of
every kernel module (:data:`KERNEL_MODULES`) to each cache key: any change to any kernel
recompiles them all, and never loads machine code built from other sources.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast, overload

import numba

__all__ = ["KERNEL_MODULES", "SOURCES_HASH", "Bound", "jit"]

F = TypeVar("F", bound=Callable[..., Any])

#: The modules that define compiled kernels, relative to the package (a test checks that
#: every module using :func:`jit` is listed).
KERNEL_MODULES: tuple[str, ...] = (
    "_jit.py",
    "agents/qlearning.py",
    "core/action.py",
    "core/indicators.py",
    "core/integration.py",
    "core/linear_solver.py",
    "core/packed.py",
    "core/predictors.py",
    "core/_rbf_kernel.py",
    "core/sensor.py",
    "core/state.py",
    "core/_svr_shrinking.py",
    "core/_svr_solver.py",
    "core/_svr_estimator.py",
    "envs/path_grid.py",
    "experiment/compiled.py",
    "experiment/_record.py",
)


def _sources_hash() -> str:
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256(numba.__version__.encode())
    for name in KERNEL_MODULES:
        digest.update(name.encode())
        path = root / name
        digest.update(path.read_bytes() if path.exists() else b"<missing>")
    return digest.hexdigest()


#: Hash of every kernel module's source (and numba's version), part of every cache key.
SOURCES_HASH = _sources_hash()


def _kernel_cache_class() -> type | None:
    try:
        from numba.core.caching import FunctionCache
    except ImportError:  # pragma: no cover - a numba without this API: plain caching
        return None

    class KernelCache(FunctionCache):
        """numba's function cache, keyed also on :data:`SOURCES_HASH`."""

        def _index_key(self, sig: Any, codegen: Any) -> tuple[Any, ...]:
            base: tuple[Any, ...] = super()._index_key(sig, codegen)  # type: ignore[no-untyped-call]
            return (*base, SOURCES_HASH)

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            found = super().load_overload(sig, target_context)  # type: ignore[no-untyped-call]
            if found is None:
                _announce_compiling()
            return found

    return KernelCache


_ANNOUNCED: list[bool] = []


def _announce_compiling() -> None:
    """Say once per process, before numba compiles the first kernel, what is happening."""
    if _ANNOUNCED:
        return
    _ANNOUNCED.append(True)
    import sys

    print(
        "sgreward: compiling the numba kernels this call needs (once per install and "
        "machine: 19-28 s for a first action, 30-35 s for a first reproduction on 2 cores, "
        "as benchmarks/rl.py and make bench measure them; later runs "
        "load them from numba's cache; `sgreward compile` builds all of them)",
        file=sys.stderr,
        flush=True,
    )


_KERNEL_CACHE = _kernel_cache_class()


@overload
def jit(fn: F) -> F: ...


@overload
def jit(*, inline: bool = False, contract: bool = False) -> Callable[[F], F]: ...


def jit(
    fn: F | None = None, *, inline: bool = False, contract: bool = False
) -> F | Callable[[F], F]:
    """``numba.njit(nogil=True)`` with an on-disk cache keyed on all kernel sources.

    Args:
        fn: The function (``@jit``), or None for ``@jit(inline=True)``.
        inline: Inline the function into its compiled callers (numba's IR inlining), for
            small kernels called in inner loops.
        contract: Let LLVM fuse a multiply and an add into one FMA (numba's
            ``fastmath={"contract"}``, no other fast-math flag): rounding changes, so only
            for code whose accuracy is stated without it (an exponential's Horner steps).
    """
    if fn is None:

        def decorate(f: F) -> F:
            return _compile(f, inline, contract)

        return decorate
    return _compile(fn, inline, contract)


def _compile(fn: F, inline: bool, contract: bool = False) -> F:
    dispatcher = numba.njit(
        nogil=True,
        inline="always" if inline else "never",
        fastmath={"contract"} if contract else False,
    )(fn)
    if _KERNEL_CACHE is not None and hasattr(dispatcher, "_cache"):
        dispatcher._cache = _KERNEL_CACHE(fn)
    else:  # pragma: no cover
        dispatcher.enable_caching()
    return cast(F, dispatcher)


class Bound:
    """A kernel called without numba's per-call type dispatch, on arguments of fixed types.

    numba's dispatcher types every argument of every call (about 60 ns an array and 370 ns
    a ``None``: 2 us for the 13 arguments of a generator's action). A ``Bound`` kernel
    looks up (or compiles, or loads from the cache) the machine code for its first call's
    argument types, then calls that directly. Every later call must pass arguments of the
    same numba types (arrays of the same dtype, dimensions and layout; ``None`` where
    ``None`` was): the caller guarantees it, as the generator does for its own buffers and
    for blocks it has made float64 and C-contiguous.
    """

    __slots__ = ("call", "kernel")

    def __init__(self, kernel: Callable[..., Any]):
        self.kernel = kernel
        #: The kernel on these argument types: after the first call, its machine code
        #: itself (calling ``call`` saves the Python frame of ``__call__``, 0.15 us).
        self.call: Callable[..., Any] = self._first

    def _first(self, *args: Any) -> Any:
        types = tuple(numba.typeof(a) for a in args)  # type: ignore[no-untyped-call]
        self.call = self.kernel.compile(types)  # type: ignore[attr-defined]
        return self.call(*args)

    def __call__(self, *args: Any) -> Any:
        return self.call(*args)
