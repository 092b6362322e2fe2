"""``sgreward compile``: compile every numba kernel into numba's cache now, not on first use."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_compile_parser", "compile_kernels"]

DESCRIPTION = """\
Compile every compiled kernel of sgreward and store the machine code in numba's on-disk
cache (beside the sources, or in $NUMBA_CACHE_DIR), so that the first reproduction, sweep
or reward on this machine does not spend its first 20 s or so compiling. `make install`
and `make reproduce` run it once after installing; later calls load the cache in about a
second. The cache is keyed on the kernels' sources, so an edited kernel is recompiled.
"""


def add_compile_parser(sub: Any) -> None:
    """Register ``compile`` on an ``argparse`` sub-parser collection."""
    p = sub.add_parser(
        "compile",
        help="compile and cache the numba kernels now (done by make install)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.set_defaults(func=compile_kernels)


def compile_kernels(args: argparse.Namespace) -> int:
    """Run :func:`sgreward._warmup.warm_up`; returns 0."""
    from sgreward._warmup import warm_up

    print(f"sgreward: kernels compiled (or loaded from the cache) in {warm_up():.1f} s")
    return 0
