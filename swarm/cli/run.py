"""``swarm run SCENARIO.toml``: one scenario, a world process plus one process per agent."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm.cli.helptext import controller_help
from swarm.core.errors import EXIT_INTERNAL, EXIT_OK
from swarm.runtime.run import TRANSPORTS

__all__ = ["main", "register"]


def register(subparsers: Any) -> None:
    """Add ``swarm run`` to ``subparsers``."""
    p = subparsers.add_parser(
        "run",
        help="run one scenario (world + one process per agent over zenoh)",
        description="Run one scenario: by default a world process plus one OS process per "
        "agent over Zenoh on 127.0.0.1 (a free port, a unique world name). Writes the run "
        "folder and prints a summary. Exit 0 when the run finished, whatever its outcome.",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="the scenario (docs/scenarios.md)")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/<scenario>-<time>)")
    p.add_argument("--controller", default=None, help=controller_help("the scenario's"))
    p.add_argument("--seed", type=int, default=0, help="seed (0)")
    p.add_argument(
        "--transport",
        choices=list(TRANSPORTS),
        default="zenoh",
        help="zenoh: one OS process per agent (default); inproc: everything in this process",
    )
    p.add_argument(
        "--mode",
        choices=["lockstep", "realtime"],
        default=None,
        help="clock mode (default: the scenario's)",
    )
    p.add_argument(
        "--net-delay",
        type=float,
        default=None,
        metavar="MS",
        help="every message an agent receives arrives MS [ms] late, plus jitter (default: the "
        "scenario's [network] delay_ms, 0)",
    )
    p.add_argument(
        "--net-jitter",
        type=float,
        default=None,
        metavar="MS",
        help="uniform extra receive delay in [0, MS] [ms] (default: [network] jitter_ms, 0)",
    )
    p.add_argument(
        "--net-loss",
        type=float,
        default=None,
        metavar="P",
        help="probability in [0, 1] that a message an agent receives is lost (default: "
        "[network] loss, 0)",
    )
    p.add_argument(
        "--no-compensation",
        action="store_true",
        help="agents do not compensate the age of their data (for the fault benchmark)",
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="also write trajectories.gif (and trajectories.mp4 when imageio-ffmpeg is "
        "installed: the video extra)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """``swarm run``: run, print the summary table, exit 0 (2 bad input, 1 internal)."""
    from rich.console import Console

    from swarm.results.report import summary_table
    from swarm.runtime.run import run_scenario
    from swarm.scenario.loader import load_scenario
    from swarm.scenario.overrides import apply_overrides

    scenario = apply_overrides(
        load_scenario(args.scenario), controller=args.controller, mode=args.mode,
        delay_ms=args.net_delay, jitter_ms=args.net_jitter, loss=args.net_loss,
    )  # fmt: skip
    try:
        result = run_scenario(
            scenario, out=Path(args.out) if args.out else None, seed=args.seed,
            transport=args.transport, progress=not args.no_progress,
            compensation=not args.no_compensation, video=args.video,
        )  # fmt: skip
    except RuntimeError as exc:
        import sys

        print(f"swarm run: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    console = Console()
    console.print(summary_table(result.report))
    console.print(f"run folder: {result.folder}")
    if result.folder is not None:
        console.print(f"replay: {result.folder / 'replay.html'} (open it in a browser)")
    return EXIT_OK
