"""``swarm plan MAP --start X,Y --goal X,Y [--radius R] [--resolution RES] [--json]``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from swarm.core.errors import EXIT_BAD_INPUT, EXIT_NOT_ARRIVED, EXIT_OK, InputError

EPILOG = """exit status: 0 path printed; 2 bad input (bad X,Y, unreadable map, start/goal
outside the map or in an inflated obstacle); 3 no path (the goal cannot be reached;
"no path" on stderr)."""


def _point(text: str) -> tuple[float, float]:
    """Parse ``X,Y`` [m, world frame]."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y in metres, e.g. 3.5,10.5; got {text!r}"
        ) from None
    if x != x or y != y or abs(x) == float("inf") or abs(y) == float("inf"):
        raise argparse.ArgumentTypeError(f"X,Y must be finite numbers, got {text!r}")
    return x, y


def register(subparsers: Any) -> None:
    """Add the ``plan`` sub-command."""
    from swarm.cli.helptext import RESOLUTION_HELP

    p = subparsers.add_parser(
        "plan",
        help="print the Theta* path for one query",
        description="Plan one any-angle (Theta*) path on a map and print it.",
        epilog=EPILOG,
    )
    p.add_argument(
        "map", metavar="MAP", help="map file (.png/.pgm image, ROS .yaml, MovingAI .map)"
    )
    p.add_argument(
        "--start", type=_point, required=True, metavar="X,Y", help="start [m, world frame]"
    )
    p.add_argument(
        "--goal", type=_point, required=True, metavar="X,Y", help="goal [m, world frame]"
    )
    p.add_argument("--radius", type=float, default=0.0, help="robot radius [m] (default 0)")
    p.add_argument("--resolution", type=float, default=None, metavar="R", help=RESOLUTION_HELP)
    p.add_argument(
        "--json", action="store_true", help='print {"length": L, "waypoints": [[x, y], ...]}'
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan and print; returns the exit status."""
    from swarm.core.maps import load_map
    from swarm.planning.thetastar import NoPathError, ThetaStar

    if not (args.radius >= 0 and args.radius != float("inf")):
        raise InputError(f"must be a finite number >= 0, got {args.radius}", field="--radius")
    grid = load_map(args.map, resolution=args.resolution)
    try:
        path = ThetaStar(grid, args.radius).plan(args.start, args.goal)
    except NoPathError as exc:
        print(f"swarm plan: no path: {exc}", file=sys.stderr)
        return EXIT_NOT_ARRIVED
    except ValueError as exc:  # start/goal outside the map or in an obstacle
        print(f"swarm plan: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps({"length": path.length, "waypoints": path.waypoints.tolist()}))
    else:
        print(
            f"path from {args.start} to {args.goal}: {path.length:.3f} m, "
            f"{len(path.waypoints)} waypoints"
        )
        for x, y in path.waypoints:
            print(f"  {x:.3f}, {y:.3f}")
    return EXIT_OK
