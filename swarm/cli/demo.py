"""``swarm demo``: the paper's Fig. 2 experiment, flow field alone vs dipole flow field."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm.core.errors import EXIT_INTERNAL, EXIT_OK

__all__ = ["main", "register"]

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_fig2.toml"
CONTROLLERS = ("flow", "dipole-flow")


def register(subparsers: Any) -> None:
    """Add ``swarm demo`` to ``subparsers``."""
    p = subparsers.add_parser(
        "demo",
        help="the paper's Fig. 2: flow field alone vs dipole flow field, as processes",
        description="Run scenarios/paper_fig2.toml twice as processes over Zenoh, with the "
        "controllers 'flow' and 'dipole-flow'; write both run folders (DIR/flow, "
        "DIR/dipole-flow) and the side-by-side figure DIR/fig2.png; print both summaries.",
    )
    p.add_argument("--out", metavar="DIR", default="runs/demo", help="output folder (runs/demo)")
    p.add_argument("--scenario", default=str(SCENARIO), help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run both experiments and write the figure."""
    import shutil
    import sys

    from rich.console import Console

    from swarm.results.plotting import save_side_by_side
    from swarm.results.report import summary_table
    from swarm.runtime.run import run_scenario
    from swarm.scenario.loader import load_scenario
    from swarm.scenario.overrides import apply_overrides

    out = Path(args.out)
    console = Console()
    scenario = load_scenario(args.scenario)
    records = []
    for name in CONTROLLERS:
        try:
            result = run_scenario(
                apply_overrides(scenario, controller=name), out=out / name, video=True
            )
        except RuntimeError as exc:
            print(f"swarm demo: {exc}", file=sys.stderr)
            return EXIT_INTERNAL
        console.print(summary_table(result.report))
        console.print(f"run folder: {result.folder}")
        if result.folder is not None:  # the animations beside the figure too
            for src, dst in (("replay.html", f"replay-{name}.html"),
                             ("trajectories.gif", f"{name}.gif"),
                             ("trajectories.mp4", f"{name}.mp4")):  # fmt: skip
                if (result.folder / src).is_file():
                    shutil.copyfile(result.folder / src, out / dst)
                    console.print(f"{src}: {out / dst}")
        records.append(result.record)
    grid = scenario.load_grid()
    fig = save_side_by_side(
        out / "fig2.png", grid, records, titles=["flow field alone", "dipole flow field"]
    )
    console.print(f"figure: {fig}")
    return EXIT_OK
