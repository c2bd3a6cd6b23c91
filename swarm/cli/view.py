"""``swarm view``: a live view of a running world in the browser (and Foxglove)."""

from __future__ import annotations

import argparse
import signal
from typing import Any

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["main", "register"]


def register(subparsers: Any) -> None:
    """Add ``swarm view`` to ``subparsers``."""
    from swarm.cli.options import add_name_argument, add_zenoh_arguments

    p = subparsers.add_parser(
        "view",
        help="watch a running world live in the browser (and in Foxglove)",
        description="Subscribe to a running world over Zenoh (as an observer: the world never "
        "waits for it) and serve a live page on http://HOST:PORT/: the map, planned paths, the "
        "bodies coloured by status, trails, contacts, each agent's data age and the world's "
        "tick rate. --foxglove also serves the stream to the Foxglove app (Foxglove WebSocket). "
        "Stop with Ctrl-C. Exit 0 when stopped; 2 bad input (including a router not reachable "
        "at --connect).",
    )
    add_name_argument(p)
    p.add_argument("--port", type=int, default=8765, help="port of the page (8765; 0: any free)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address the page listens on (127.0.0.1: this host only; 0.0.0.0 exposes it "
        "to the network, deliberately)",
    )
    p.add_argument("--fps", type=float, default=10.0, help="frames at most [1/s] (10)")
    p.add_argument(
        "--foxglove",
        action="store_true",
        help="also serve a Foxglove WebSocket server (open ws://HOST:FOXGLOVE_PORT in Foxglove)",
    )
    p.add_argument("--foxglove-port", type=int, default=8766, help="its port (8766; 0: any)")
    add_zenoh_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Serve the live view until SIGINT/SIGTERM."""
    from swarm.cli.options import zenoh_options
    from swarm.transport.zenoh import open_transport
    from swarm.view.live import ViewConfig, run_view

    for flag, value in (("--port", args.port), ("--foxglove-port", args.foxglove_port)):
        if not 0 <= value <= 65535:
            raise InputError(f"must be a port in 0-65535, got {value}", field=flag)
    if not args.fps > 0:
        raise InputError(f"must be > 0, got {args.fps}", field="--fps")
    config = ViewConfig(world=args.name, host=args.host, port=args.port, fps=args.fps,
                        foxglove_port=args.foxglove_port if args.foxglove else None)  # fmt: skip
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def ready(server: Any, fox_port: int | None) -> None:
        print(f"swarm view: {server.url} (world {args.name!r})", flush=True)
        if fox_port is not None:
            host = "127.0.0.1" if args.host in ("", "0.0.0.0") else args.host
            print(f"swarm view: Foxglove WebSocket ws://{host}:{fox_port}", flush=True)

    transport = open_transport(zenoh_options(args), "agent")
    try:
        try:
            run_view(config, transport, lambda: stop["flag"], ready)
        except OSError as exc:  # the port is taken, or the address is not ours
            raise InputError(
                f"cannot serve on {args.host}:{args.port}: {exc.strerror or exc}",
                field="--host/--port",
                fix="choose another --port (0: any free port)",
            ) from None
    finally:
        transport.close()
    return EXIT_OK
