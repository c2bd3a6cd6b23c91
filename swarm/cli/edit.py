"""``swarm edit``: change the static map of a running world (a door closes, a box appears)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["main", "register"]


def register(subparsers: Any) -> None:
    """Add ``swarm edit`` to ``subparsers``."""
    from swarm.cli.options import add_name_argument, add_zenoh_arguments

    p = subparsers.add_parser(
        "edit",
        help="change the map of a running world (add or remove obstacle rectangles)",
        description="Ask a running world (swarm world, swarm run) to change its static map: "
        "--add rectangles become obstacles, --remove rectangles become free (removals first), "
        "or --map replaces the whole map (same size and resolution). The world applies the "
        "change at once and publishes it as a new map version; every agent updates its copy and "
        "replans only if the change cuts the path it still has to drive. A rectangle that would "
        "overlap a robot is refused (try again once it has passed). Exit 0 applied (the new "
        "version is printed), 2 bad input or refused (the reason is printed), including no "
        "world answering.",
    )
    add_name_argument(p)
    p.add_argument(
        "--add",
        action="append",
        default=[],
        metavar="X0,Y0,X1,Y1",
        help="a rectangle [m, world frame] that becomes an obstacle (repeatable)",
    )
    p.add_argument(
        "--remove",
        action="append",
        default=[],
        metavar="X0,Y0,X1,Y1",
        help="a rectangle [m, world frame] that becomes free (repeatable)",
    )
    p.add_argument(
        "--map",
        metavar="FILE",
        help="replace the whole map by this image / .yaml "
        "/ .map file (same size and resolution as the world's)",
    )
    p.add_argument(
        "--resolution",
        type=float,
        default=None,
        help="[m/cell] of --map when the file has none (PNG/PGM)",
    )
    p.add_argument("--timeout", type=float, default=10.0,
                   help="[s] wait this long for the world's answer (10)")  # fmt: skip
    add_zenoh_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Send the edit, print the world's answer."""
    from swarm.cli.options import zenoh_options
    from swarm.core.edits import MapEdit, parse_rect
    from swarm.wire import keys
    from swarm.wire import messages as m

    rects: dict[str, list[Any]] = {"add": [], "remove": []}
    for flag in ("add", "remove"):
        for text in getattr(args, flag):
            try:
                rect = parse_rect(text)
            except ValueError as exc:
                raise InputError(str(exc), field=f"--{flag}") from None
            if not (rect[0] < rect[2] and rect[1] < rect[3]):
                raise InputError(f"{text!r} is empty", field=f"--{flag}",
                                 fix="write X0,Y0,X1,Y1 with X0 < X1 and Y0 < Y1")  # fmt: skip
            rects[flag].append(rect)
    if args.map and (rects["add"] or rects["remove"]):
        raise InputError("give either --map or --add/--remove, not both", field="--map")
    if not args.map and not (rects["add"] or rects["remove"]):
        raise InputError("nothing to change", fix="give --add X0,Y0,X1,Y1, --remove ... or --map")
    if not args.timeout > 0:
        raise InputError(f"must be > 0, got {args.timeout}", field="--timeout")
    payload: bytes
    if args.map:
        from swarm.core.maps import load_map

        grid = load_map(args.map, resolution=args.resolution)
        payload = m.encode(m.MapData.from_grid(grid))
        what = f"map {args.map}"
    else:
        edit = MapEdit(tuple(rects["add"]), tuple(rects["remove"]))
        payload = m.encode(m.EditRequest.of(edit, "swarm edit"))
        what = edit.describe()

    from swarm.transport.zenoh import open_transport

    transport = open_transport(zenoh_options(args), "agent")
    try:
        pending = transport.query(keys.edit_key(args.name), payload, args.timeout)
        deadline = time.monotonic() + args.timeout + 1.0
        replies = pending.poll()
        while replies is None and time.monotonic() < deadline:
            transport.wait(0.05)
            replies = pending.poll()
    finally:
        transport.close()
    for raw in replies or []:
        try:
            reply = m.decode(raw)
        except m.MessageError:
            continue
        if isinstance(reply, m.EditReply):
            if not reply.accepted:
                raise InputError(f"world {args.name!r} refused the edit: {reply.reason}")
            print(f"swarm edit: world {args.name!r} applied {what}: map version {reply.version}")
            return EXIT_OK
    raise InputError(
        f"no world {args.name!r} answered within {args.timeout:g} s",
        fix="is it running? check --name and the Zenoh options (--connect)",
    )
