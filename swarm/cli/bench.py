"""``swarm bench NAME [options]``: the benchmarks, one module each in ``swarm/bench/NAME.py``.

Each benchmark module provides ``register(subparsers)`` (adds its parser and sets ``func``), prints
a table and writes JSON.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

BENCHMARKS = ("planner", "runtime", "scenarios", "faults", "scale", "floor", "random", "pareto")


def register(subparsers: Any) -> None:
    """Add ``bench`` and one sub-command per available benchmark."""
    p = subparsers.add_parser(
        "bench", help="run a benchmark (table + JSON)", description="Run one benchmark."
    )
    sub = p.add_subparsers(dest="benchmark", metavar="NAME")
    sub.required = True
    for name in BENCHMARKS:
        import_module(f"swarm.bench.{name}").register(sub)
