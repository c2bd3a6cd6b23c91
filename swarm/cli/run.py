"""``swarm run SCENARIO.toml``: one scenario, a world process plus one process per agent."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from swarm.core.errors import EXIT_INTERNAL, EXIT_OK

__all__ = ["main", "register", "run_scenario"]


def register(subparsers: Any) -> None:
    """Add ``swarm run`` to ``subparsers``."""
    p = subparsers.add_parser(
        "run",
        help="run one scenario (world + one process per agent over zenoh)",
        description="Run one scenario: by default a world process plus one OS process per "
        "agent over Zenoh on 127.0.0.1 (a free port, a unique world name). Writes the run "
        "folder and prints a summary. Exit 0 when the run finished, whatever its outcome.",
    )
    p.add_argument("scenario", metavar="SCENARIO.toml")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/<scenario>-<time>)")
    p.add_argument("--controller", default=None, help="override the scenario's controller")
    p.add_argument("--seed", type=int, default=0, help="seed (0)")
    p.add_argument("--transport", choices=["zenoh", "inproc"], default="zenoh")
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
        help="every message an agent receives arrives MS [ms] late (plus jitter)",
    )
    p.add_argument(
        "--net-jitter",
        type=float,
        default=None,
        metavar="MS",
        help="uniform extra receive delay in [0, MS] [ms]",
    )
    p.add_argument(
        "--net-loss",
        type=float,
        default=None,
        metavar="P",
        help="probability that a message an agent receives is lost",
    )
    p.add_argument(
        "--no-compensation",
        action="store_true",
        help="agents do not compensate the age of their data (for the fault benchmark)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def run_scenario(
    path: str | Path,
    *,
    out: Path | None = None,
    controller: str | None = None,
    seed: int = 0,
    transport: str = "zenoh",
    mode: str | None = None,
    net: tuple[float | None, float | None, float | None] = (None, None, None),
    progress: bool = True,
    compensation: bool = True,
) -> tuple[Path, dict[str, object]]:
    """Run the scenario at ``path``; returns the run folder and its loaded report."""
    from swarm.results.report import annotate_from_scenario, load_report, write_run_folder
    from swarm.scenario.loader import apply_overrides, load_scenario

    scenario = load_scenario(path)
    scenario = apply_overrides(
        scenario, controller=controller, mode=mode,
        delay_ms=net[0], jitter_ms=net[1], loss=net[2],
    )  # fmt: skip
    if out is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{scenario.name}-{stamp}"
    out = Path(out)
    if transport == "inproc":
        from swarm.runtime.inproc import run_inproc

        record = run_inproc(scenario, seed=seed, compensation=compensation)
        annotate_from_scenario(record, scenario)
        write_run_folder(out, record, scenario.load_grid())
        return out, load_report(out)
    from swarm.runtime.launcher import LaunchOptions, launch

    report = launch(
        scenario,
        LaunchOptions(
            out=out, seed=seed, controller=controller, progress=progress, compensation=compensation
        ),
    )
    return out, report


def main(args: argparse.Namespace) -> int:
    """``swarm run``: run, print the summary table, exit 0 (2 bad input, 1 internal)."""
    from rich.console import Console

    from swarm.results.report import summary_table

    try:
        out, report = run_scenario(
            args.scenario, out=Path(args.out) if args.out else None,
            controller=args.controller, seed=args.seed, transport=args.transport,
            mode=args.mode, net=(args.net_delay, args.net_jitter, args.net_loss),
            progress=not args.no_progress, compensation=not args.no_compensation,
        )  # fmt: skip
    except RuntimeError as exc:
        import sys

        print(f"swarm run: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    console = Console()
    console.print(summary_table(report))
    console.print(f"run folder: {out}")
    return EXIT_OK
