"""The options every command that talks shares, and the environment that can set them.

One helper adds the same ``--connect/--listen/--mode/--zenoh-config`` (and TLS) options to every
command, as the zenoh-python examples do; :func:`zenoh_options` completes them from the
environment (:data:`ENV_VARS`; options given on the command line win) into a
:class:`~swarm.transport.zenoh.ZenohOptions` for :func:`~swarm.transport.zenoh.open_transport`.
"""

from __future__ import annotations

import argparse
import os

from swarm.core.errors import InputError
from swarm.transport.zenoh import (
    DEFAULT_ENDPOINT,
    DEFAULT_GIVE_UP,
    DEFAULT_ROUTER_ENDPOINT,
    SESSION_MODES,
    ZenohOptions,
)
from swarm.wire.keys import DEFAULT_WORLD

__all__ = [
    "ENV_VARS",
    "add_name_argument",
    "add_zenoh_arguments",
    "describe_session",
    "zenoh_options",
]

ENV_VARS: dict[str, str] = {
    "SWARM_CONNECT": "endpoints to connect to, comma-separated (--connect)",
    "SWARM_LISTEN": "endpoints to listen on, comma-separated (--listen)",
    "SWARM_MODE": "zenoh session mode: peer, client or router (--mode)",
    "SWARM_ZENOH_CONFIG": "zenoh JSON5 configuration file used as the base (--zenoh-config)",
    "SWARM_NAME": "world name of `swarm world` and `swarm agent` (--name; default: default)",
    "SWARM_CONNECT_TIMEOUT": "seconds a client waits for its router before giving up (30)",
    "SWARM_TLS_CA": "PEM file of the CA that signed the router's certificate (--tls-ca)",
    "SWARM_TLS_CERT": "PEM certificate this session presents (--tls-cert)",
    "SWARM_TLS_KEY": "PEM private key of --tls-cert (--tls-key)",
    "SWARM_USER": "user name for zenoh user/password authentication",
    "SWARM_PASSWORD": "password for zenoh user/password authentication",
    "SWARM_AUTH_DICTIONARY": "router: file of user:password lines it accepts (--auth-dictionary)",
}
"""Every environment variable of the shared Zenoh options and of the world name, with what it
sets (the scenario slot's are in :data:`swarm.agent.slots.ENV_VARS`)."""


def add_name_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--name NAME`` (the world name that namespaces every key) to ``parser``; its
    default is ``SWARM_NAME`` from the environment, else ``default``."""
    parser.add_argument(
        "--name",
        type=_world_name,
        default=os.environ.get("SWARM_NAME") or DEFAULT_WORLD,
        help=f"world name (default: {DEFAULT_WORLD}); env SWARM_NAME",
    )


def _world_name(value: str) -> str:
    """``--name`` (or ``SWARM_NAME``) checked as one key chunk: a bad one is a usage error."""
    from swarm.wire.keys import check_name

    try:
        return check_name("--name", value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_zenoh_arguments(
    parser: argparse.ArgumentParser, *, mode_flag: str | None = "--mode"
) -> None:
    """Add the shared Zenoh options to ``parser``: ``--connect``, ``--listen``, ``--mode``
    (left out when ``mode_flag`` is ``None``), ``--zenoh-config``, ``--tls-ca``,
    ``--tls-cert``, ``--tls-key``. Each falls back to its variable of :data:`ENV_VARS` (read
    by :func:`zenoh_options`)."""
    g = parser.add_argument_group(
        "zenoh options (environment: SWARM_CONNECT, SWARM_LISTEN, SWARM_MODE, ...)"
    )
    router = mode_flag is None  # `swarm router`: always a router, its own defaults
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="another router to join, repeatable (default: none); env SWARM_CONNECT "
        "(comma-separated)"
        if router
        else f"endpoint to connect to, repeatable (default: {DEFAULT_ENDPOINT} for agents "
        "and clients); env SWARM_CONNECT (comma-separated)",
    )
    g.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ROUTER_ENDPOINT}); env "
        "SWARM_LISTEN"
        if router
        else f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT} for a peer "
        f"world, none for agents and clients); env SWARM_LISTEN",
    )
    if mode_flag is not None:
        g.add_argument(
            mode_flag,
            dest="zenoh_mode",
            choices=list(SESSION_MODES),
            default=None,
            help="zenoh session mode (default peer; use client behind a `swarm router`); "
            "env SWARM_MODE",
        )
    g.add_argument(
        "--zenoh-config", metavar="FILE", help="zenoh JSON5 configuration file; env "
        "SWARM_ZENOH_CONFIG",
    )  # fmt: skip
    g.add_argument("--tls-ca", metavar="PEM", help="CA certificate for tls/ endpoints; env "
                   "SWARM_TLS_CA")  # fmt: skip
    g.add_argument("--tls-cert", metavar="PEM", help="certificate for tls/ endpoints; env "
                   "SWARM_TLS_CERT")  # fmt: skip
    g.add_argument("--tls-key", metavar="PEM", help="private key of --tls-cert; env "
                   "SWARM_TLS_KEY")  # fmt: skip


def _split(value: str | None) -> tuple[str, ...]:
    return tuple(p.strip() for p in (value or "").split(",") if p.strip())


def _file(value: str | None, field: str) -> str | None:
    if value and not os.path.isfile(value):
        raise InputError("no such file", file=value, field=field, fix="give an existing file")
    return value or None


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    """The options of :func:`add_zenoh_arguments`, completed from the environment.

    The client's give-up time is the command's ``--connect-timeout`` when it has one, else
    ``SWARM_CONNECT_TIMEOUT``, else :data:`DEFAULT_GIVE_UP`."""
    env = os.environ
    mode = getattr(args, "zenoh_mode", None) or env.get("SWARM_MODE") or None
    if mode is not None and mode not in SESSION_MODES:
        raise InputError(
            f"unknown zenoh mode {mode!r}", field="SWARM_MODE", fix="use peer, client or router"
        )
    connect = tuple(args.connect or ()) or _split(env.get("SWARM_CONNECT"))
    listen = tuple(args.listen or ()) or _split(env.get("SWARM_LISTEN"))
    cfg = _file(args.zenoh_config or env.get("SWARM_ZENOH_CONFIG"), "--zenoh-config")
    give_up = getattr(args, "connect_timeout", None)
    if give_up is None:
        raw = env.get("SWARM_CONNECT_TIMEOUT")
        try:
            give_up = float(raw) if raw else DEFAULT_GIVE_UP
        except ValueError:
            raise InputError(
                f"not a number: {raw!r}", field="SWARM_CONNECT_TIMEOUT", fix="seconds, e.g. 30"
            ) from None
    if not give_up > 0:
        raise InputError("must be > 0", field="--connect-timeout/SWARM_CONNECT_TIMEOUT")
    user, password = env.get("SWARM_USER") or None, env.get("SWARM_PASSWORD") or None
    if (user is None) != (password is None):
        raise InputError(
            "user/password authentication needs both",
            field="SWARM_USER/SWARM_PASSWORD",
            fix="set both or neither",
        )
    return ZenohOptions(
        mode=mode,
        connect=connect,
        listen=listen,
        config_file=cfg,
        give_up=float(give_up),
        tls_ca=_file(getattr(args, "tls_ca", None) or env.get("SWARM_TLS_CA"), "--tls-ca"),
        tls_cert=_file(getattr(args, "tls_cert", None) or env.get("SWARM_TLS_CERT"), "--tls-cert"),
        tls_key=_file(getattr(args, "tls_key", None) or env.get("SWARM_TLS_KEY"), "--tls-key"),
        user=user,
        password=password,
        auth_dictionary=_file(
            getattr(args, "auth_dictionary", None) or env.get("SWARM_AUTH_DICTIONARY"),
            "--auth-dictionary",
        ),
    )


def describe_session(options: ZenohOptions, role: str) -> str:
    """How a session of ``role`` ("world", "agent", ...) with ``options`` reaches the others, in
    words for the log: ``"peer, listening on tcp/127.0.0.1:7447"``, ``"client, connecting to
    tcp/10.0.0.1:7447"`` (the endpoints :func:`~swarm.transport.zenoh.zenoh_config` chose)."""
    import json

    from swarm.transport.zenoh import zenoh_config

    conf = zenoh_config(options, role)  # type: ignore[arg-type]
    parts = [str(json.loads(conf.get_json("mode")))]
    for key, verb in (("listen", "listening on"), ("connect", "connecting to")):
        eps = json.loads(conf.get_json(f"{key}/endpoints") or "[]")
        if eps:
            parts.append(f"{verb} {', '.join(eps)}")
    if options.config_file:
        parts.append(f"configuration {options.config_file}")
    return ", ".join(parts)
