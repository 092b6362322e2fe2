"""``sgreward inspect BAG``: the topics of a ROS 2 bag, their types, counts and numeric fields.

What a config's ``[[sensor]]`` ``topic`` and ``field`` can name
(:func:`sgreward.replay.bag.inspect_bag`).
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from dataclasses import asdict

from sgreward.replay.bag import inspect_bag

__all__ = ["add_inspect_parser", "run_inspect"]

#: Numeric fields shown per topic (``--all`` shows every one).
SHOWN_FIELDS = 24


def add_inspect_parser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Register ``sgreward inspect`` (its ``func`` is :func:`run_inspect`)."""
    p = subparsers.add_parser(
        "inspect",
        help="list a ROS 2 bag's topics, types, counts and numeric fields",
        description=(
            "List the topics of a ROS 2 bag (a rosbag2 folder, sqlite3 or MCAP storage, or an "
            ".mcap file): message type, message count, whether it has header stamps, and "
            "the numeric fields a [[sensor]] can read (topic = ..., field = ...; sequences "
            "sized by the topic's first message; a type whose fields fan out is listed up to a "
            "bound, with a note). Needs the [ros] extra."
        ),
    )
    p.add_argument("bag", metavar="BAG", help="a rosbag2 folder or an .mcap file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--all", action="store_true", help="list every numeric field")
    p.set_defaults(func=run_inspect)
    return p


_INDEXED = re.compile(r"(.*)\[(\d+)\]$")


def compact(fields: Sequence[str]) -> list[str]:
    """Runs of one array's elements as one entry: ``effort[0..5]``."""
    out: list[str] = []
    run: tuple[str, int, int] | None = None
    for name in [*fields, ""]:
        m = _INDEXED.fullmatch(name)
        if run is not None and m and m.group(1) == run[0] and int(m.group(2)) == run[2] + 1:
            run = (run[0], run[1], run[2] + 1)
            continue
        if run is not None:
            prefix, lo, hi = run
            out.append(f"{prefix}[{lo}]" if lo == hi else f"{prefix}[{lo}..{hi}]")
            run = None
        if m:
            run = (m.group(1), int(m.group(2)), int(m.group(2)))
        elif name:
            out.append(name)
    return out


def run_inspect(args: argparse.Namespace) -> int:
    """``sgreward inspect``: returns 0; raises :class:`~sgreward.SGRError` on a bad bag."""
    topics = inspect_bag(args.bag)
    if args.json:
        print(json.dumps([asdict(t) for t in topics], indent=1))
        return 0
    print(f"{args.bag}: {len(topics)} topics, {sum(t.count for t in topics)} messages")
    for t in topics:
        stamp = "header stamps" if t.stamped else "no header (receive time)"
        print(f"\n{t.topic}  {t.msgtype}  {t.count} messages, {stamp}")
        fields = compact(t.fields)
        shown = fields if args.all else fields[:SHOWN_FIELDS]
        if not fields and not t.note:
            print("  (no numeric fields)")
        for name in shown:
            print(f"  {name}")
        if len(shown) < len(fields):
            print(f"  ... {len(fields) - len(shown)} more (--all lists them)")
        if t.note:
            print(f"  ({t.note})")
    return 0
