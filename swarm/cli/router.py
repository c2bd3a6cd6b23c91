"""``swarm router``: a Zenoh router as a plain Python session in router mode (no ``zenohd``).

Worlds and agents on any number of hosts run in *client* mode and connect to it
(``--mode client --connect tcp/ROUTER:7447``). Since zenoh 1.9 a router does not relay
between two *peers* that are not directly connected, so behind a router everyone is a client;
routers may connect to each other (``--connect tcp/OTHER:7447``) to join sites.

It prints one line per endpoint it listens on (``swarm router: listening on EP``), then
``swarm router: ready``, and serves until SIGINT or SIGTERM (exit 0).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from swarm.core.errors import EXIT_OK

__all__ = ["main", "register"]


def register(subparsers: Any) -> None:
    """Add ``swarm router`` to ``subparsers``."""
    from swarm.cli.options import add_zenoh_arguments
    from swarm.transport.zenoh import DEFAULT_ROUTER_ENDPOINT

    p = subparsers.add_parser(
        "router",
        help="run a zenoh router that worlds and agents (in client mode) connect to",
        description="Run a zenoh router (a Python session in router mode). Worlds and agents "
        "connect to it with --mode client --connect tcp/HOST:7447. Listens on "
        f"{DEFAULT_ROUTER_ENDPOINT} unless --listen is given; --connect joins other routers. "
        "Serves until SIGINT/SIGTERM.",
    )
    p.add_argument(
        "--auth-dictionary",
        metavar="FILE",
        help="accept only sessions whose user/password is a `user:password` line of FILE "
        "(env SWARM_AUTH_DICTIONARY)",
    )
    add_zenoh_arguments(p, mode_flag=None)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Serve as a router until a signal stops it; exit 0 (2 for a bad option or endpoint)."""
    from swarm.cli.options import zenoh_options
    from swarm.transport.zenoh import DEFAULT_ROUTER_ENDPOINT, ZenohOptions, open_session

    opts = zenoh_options(args)
    opts = ZenohOptions(**{**opts.__dict__, "mode": "router"})
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    session = open_session(opts, "router")
    try:
        listen = opts.listen or (() if opts.config_file else (DEFAULT_ROUTER_ENDPOINT,))
        for ep in listen:
            print(f"swarm router: listening on {ep}", flush=True)
        if opts.config_file:
            print(f"swarm router: configuration {opts.config_file}", flush=True)
        for ep in opts.connect:
            print(f"swarm router: connecting to {ep}", flush=True)
        print(f"swarm router: ready (zid {session.info.zid()})", flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    print("swarm router: stopped", file=sys.stderr, flush=True)
    return EXIT_OK
