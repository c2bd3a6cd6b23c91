"""``swarm world``: the world (pymunk) process alone, serving spawn requests until stopped."""

from __future__ import annotations

import argparse
import logging
import signal
from pathlib import Path
from typing import Any

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["main", "register"]

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    """Add ``swarm world`` to ``subparsers``."""
    from swarm.cli.helptext import RESOLUTION_HELP, controller_help
    from swarm.cli.options import add_name_argument, add_zenoh_arguments

    p = subparsers.add_parser(
        "world",
        help="run only the world process, serving spawn requests until stopped",
        description="Run the world: step the physics, broadcast the state, serve spawn and map "
        "requests. With --scenario it runs that scenario's schedule and ends at its time limit "
        "(or when every agent is done); with --map it serves until stopped (SIGINT/SIGTERM). "
        "--out writes the run folder at the end. Note: --mode is the zenoh session mode; the "
        "clock mode is --clock. Exit 0 when it ended or was stopped; 2 bad input, including a "
        "router not reachable at --connect within SWARM_CONNECT_TIMEOUT (a client names a "
        "router that is not there: the option or the environment is wrong); 1 internal error.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", metavar="S.toml", help="scenario file")
    src.add_argument("--map", metavar="MAP", help="map file (.png/.pgm, ROS .yaml, MovingAI .map)")
    p.add_argument("--resolution", type=float, default=None, metavar="R", help=RESOLUTION_HELP)
    add_name_argument(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        help="write the run folder here: trajectories.csv, run.mcap and a report.json "
        "checkpoint as the run goes (a killed world loses at most a second), the rest at the end",
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="with --out: also write trajectories.gif (and .mp4 with imageio-ffmpeg)",
    )
    p.add_argument(
        "--clock",
        choices=["lockstep", "realtime"],
        default=None,
        help="clock mode (default: the scenario's, realtime with --map)",
    )
    p.add_argument("--controller", default=None,
                   help=controller_help("the scenario's; with --map each agent's own"))  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed recorded in the report (0)")
    p.add_argument("--rate", type=float, default=20.0, help="broadcast rate with --map [Hz]")
    p.add_argument("--dt", type=float, default=0.01, help="physics step with --map [s]")
    p.add_argument(
        "--overload-grace",
        type=float,
        default=None,
        metavar="S",
        help="realtime: a token that goes while this world is itself starved for CPU waits S s "
        "for it to come back before the agent is declared lost (10; 0: at once, as a world "
        "with CPU to spare would)",
    )
    p.add_argument(
        "--max-agents",
        type=int,
        default=1000,
        metavar="N",
        help="refuse spawn requests beyond N agents (1000)",
    )
    p.add_argument("--transport-label", default="zenoh", help=argparse.SUPPRESS)
    add_zenoh_arguments(p)
    p.set_defaults(func=main)


def world_config(args: argparse.Namespace) -> tuple[Any, Any]:
    """The :class:`world.process.WorldConfig` that ``args`` ask for and the scenario it comes
    from (``None`` with ``--map``); bad input raises InputError."""
    import dataclasses
    import math

    from world.process import WorldConfig

    scenario = None
    if args.scenario:
        from swarm.scenario.loader import load_scenario
        from swarm.scenario.overrides import apply_overrides

        scenario = apply_overrides(
            load_scenario(args.scenario), controller=args.controller, mode=args.clock
        )
        config = WorldConfig.from_scenario(
            scenario, seed=args.seed, transport=args.transport_label, name=args.name
        )
    else:
        from swarm.core.maps import load_map

        if not (args.rate > 0 and args.dt > 0):
            raise InputError("must be > 0", field="--rate/--dt")
        config = WorldConfig(
            grid=load_map(args.map, resolution=args.resolution),
            name=args.name,
            scenario=Path(args.map).stem,
            dt=args.dt,
            rate=args.rate,
            time_limit=None,
            mode=args.clock or "realtime",
            controller=args.controller or "",
            seed=args.seed,
            end_when_done=False,
        )
    if args.max_agents < 0:
        raise InputError(f"must be >= 0, got {args.max_agents}", field="--max-agents")
    config = dataclasses.replace(config, max_agents=args.max_agents)
    if args.overload_grace is not None:
        if not (math.isfinite(args.overload_grace) and args.overload_grace >= 0):
            raise InputError(f"must be a finite number >= 0 [s], got {args.overload_grace}",
                             field="--overload-grace")  # fmt: skip
        config = dataclasses.replace(config, overload_grace=args.overload_grace)
    return config, scenario


def main(args: argparse.Namespace) -> int:
    """Serve the world of ``args`` until it ends or a signal stops it."""
    from swarm.cli.options import describe_session, zenoh_options
    from swarm.transport.zenoh import open_transport
    from world.process import WorldProcess, serve

    config, scenario = world_config(args)
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    options = zenoh_options(args)
    process = WorldProcess(config, open_transport(options, "world"))
    g = config.grid
    limit = "none" if config.time_limit is None else f"{config.time_limit:g} s"
    log.info(
        f"world {config.name!r} up ({describe_session(options, 'world')}): map {g.source}, "
        f"{g.width} x {g.height} cells of {g.resolution:g} m ({g.width * g.resolution:g} x "
        f"{g.height * g.resolution:g} m), {config.mode} clock, {config.rate:g} Hz, dt "
        f"{config.dt:g} s, time limit {limit}, {len(config.schedule)} scheduled agents, "
        f"controller {config.controller or 'each agent its own (default dipole-flow)'}"
    )
    stream = None
    try:
        if args.out:
            from swarm.results.stream import RunStream

            meta = {"scenario": config.scenario, "world": config.name, "seed": config.seed,
                    "controller": config.controller, "mode": config.mode}  # fmt: skip
            stream = process.stream = RunStream(Path(args.out), config.grid, meta=meta)
        record = serve(process, lambda: stop["flag"])
    finally:
        process.close()
        if stream is not None:
            stream.close()
    if stream is not None:
        from swarm.results.report import annotate_from_scenario

        if scenario is not None:
            annotate_from_scenario(record, scenario)
        stream.finish(record, config.grid, video=args.video)
    return EXIT_OK
