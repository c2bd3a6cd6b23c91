"""The Zenoh transport: sessions configured for the runtime's roles (world, agent, router).

Design (measured facts in the project's Zenoh notes):

* Every subscription, liveliness subscription and queryable is a ``RingChannel``: the Zenoh
  network thread only pushes into it and never waits for Python or the GIL. One small *pump*
  thread per channel blocks in ``recv()`` (which releases the GIL), moves the raw bytes into the
  owner's bounded ring (:class:`swarm.transport.base.Subscription`) and rings a doorbell;
  :meth:`ZenohTransport.wait` sleeps on that doorbell with a timeout. So the owner's main loop
  neither spins nor blocks forever, and no user code runs on Zenoh's threads. Closing the
  session ends every ``recv()`` with an error, which ends the pumps.
* Replies to ``get`` use a small ``FifoChannel`` (a ``RingChannel`` is deleted with its
  pending replies when the query finishes).
* Multicast scouting off, gossip off, explicit endpoints; ``transport/link/tx/lease`` 2000 ms so
  that a frozen or cut-off peer's liveliness token disappears in about 2 s.
* Publishers use congestion control BLOCK: lockstep runs must not lose a command silently;
  only ``droppable`` samples (states, which the next tick supersedes) use DROP, so that one
  congested link never stalls the world.

Topologies (``docs/deploy.md``):

* one host, no router: the world listens on ``tcp/127.0.0.1:7447`` (peer), agents connect to it;
* through a router (``swarm router``, any number of hosts): world and agents run in *client*
  mode and connect to the router. Since zenoh 1.9 a router does not relay between two peers
  that are not directly connected, so behind a router everyone must be a client (or a router).

A client waits for its router up to ``give_up`` seconds (the agent's ``--connect-timeout``, or
``SWARM_CONNECT_TIMEOUT``; default 30 s), retrying every 0.25-1 s, then gives up:
:func:`open_transport` raises :class:`RouterUnreachable` (an :class:`InputError` naming
``--connect``). ``swarm agent`` turns it into exit 3 ("could not arrive"); every other command
exits 2 with the endpoint it tried, like any other option that names nothing usable.

The command-line options and environment variables that fill :class:`ZenohOptions` live with
the CLI (:mod:`swarm.cli.options`).
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import threading
from dataclasses import dataclass
from typing import Any, Literal

import zenoh

from swarm.core.errors import InputError
from swarm.transport.base import (
    IncomingQuery,
    LivelinessChange,
    LivelinessSubscription,
    PendingQuery,
    Queryable,
    Received,
    Subscription,
    Token,
    Transport,
)

__all__ = [
    "DEFAULT_ENDPOINT",
    "DEFAULT_GIVE_UP",
    "DEFAULT_ROUTER_ENDPOINT",
    "LEASE_MS",
    "SESSION_MODES",
    "ZENOH_PORT",
    "RouterUnreachable",
    "ZenohOptions",
    "ZenohTransport",
    "open_session",
    "open_transport",
    "zenoh_config",
]

ZENOH_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{ZENOH_PORT}"
DEFAULT_ROUTER_ENDPOINT = f"tcp/0.0.0.0:{ZENOH_PORT}"
LEASE_MS = 2000
DEFAULT_GIVE_UP = 30.0
Role = Literal["world", "agent", "router"]
SESSION_MODES = ("peer", "client", "router")
"""Zenoh session modes (``--mode``)."""


@dataclass(frozen=True)
class ZenohOptions:
    """Where and how a session talks.

    Empty ``listen``/``connect`` mean the role's default; ``mode`` ``None`` means peer (or the
    config file's mode); ``config_file`` (JSON5) is the base configuration when given.
    ``give_up`` [s, wall]: how long a client waits for its router. TLS files are PEM paths;
    ``user``/``password`` enable zenoh's user/password authentication, ``auth_dictionary``
    (``user:password`` lines) is what a router accepts."""

    mode: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    give_up: float = DEFAULT_GIVE_UP
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    user: str | None = None
    password: str | None = None
    auth_dictionary: str | None = None


def _mode(options: ZenohOptions, role: Role, conf: zenoh.Config | None) -> str:
    if options.mode is not None:
        return options.mode
    if role == "router":
        return "router"
    if conf is not None:
        with contextlib.suppress(Exception):
            found = json.loads(conf.get_json("mode"))
            if found in SESSION_MODES:
                return str(found)
    return "peer"


def zenoh_config(options: ZenohOptions, role: Role) -> zenoh.Config:
    """A Zenoh configuration for ``role`` from ``options`` (see the module docstring).

    Without a config file: multicast and gossip scouting off, lease :data:`LEASE_MS`, Zenoh's
    shared-memory transport off (nothing uses it), default endpoints per role and mode. A
    config file is the base; options given override it."""
    if options.config_file:
        try:
            conf = zenoh.Config.from_file(options.config_file)
        except Exception as exc:
            raise InputError(f"not a valid zenoh config: {exc}", file=options.config_file) from None
        mode = _mode(options, role, conf)
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        # Nothing here allocates shared-memory buffers; with the transport on, every session
        # runs its watchdog and negotiates it with each peer: 0.035 ms of Zenoh's threads per
        # process and tick among 100 processes (docs/runtime.md, "Transport").
        conf.insert_json5("transport/shared_memory/enabled", "false")
        mode = _mode(options, role, None)
    conf.insert_json5("mode", json.dumps(mode))
    listen = list(options.listen)
    connect = list(options.connect)
    if not options.config_file and not listen and not connect:
        if mode == "router":
            listen = [DEFAULT_ROUTER_ENDPOINT]
        elif role == "world" and mode == "peer":
            listen = [DEFAULT_ENDPOINT]
        else:
            connect = [DEFAULT_ENDPOINT]
    if mode == "client":
        listen = []  # a client does not accept sessions
    if listen or not options.config_file:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect or not options.config_file:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if mode == "client":
        # Wait for the router (started later, restarting) up to our own give-up time.
        conf.insert_json5("connect/timeout_ms", str(round(options.give_up * 1000)))
        conf.insert_json5("connect/exit_on_failure", "true")
        conf.insert_json5(
            "connect/retry",
            "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}",
        )
    # The CA verifies the other side; a listening session presents its certificate; a client
    # presents one only when given (mutual TLS).
    tls: dict[str, str | None] = {"root_ca_certificate": options.tls_ca}
    if listen or mode == "router":
        tls |= {"listen_certificate": options.tls_cert, "listen_private_key": options.tls_key}
    else:
        tls |= {"connect_certificate": options.tls_cert, "connect_private_key": options.tls_key}
    for key, value in tls.items():
        if value:
            conf.insert_json5(f"transport/link/tls/{key}", json.dumps(os.path.abspath(value)))
    if options.user and options.password:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(options.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(options.password))
    if options.auth_dictionary:
        conf.insert_json5(
            "transport/auth/usrpwd/dictionary_file",
            json.dumps(os.path.abspath(options.auth_dictionary)),
        )
    return conf


class _ZenohQuery(IncomingQuery):
    def __init__(self, query: Any) -> None:
        self._query = query
        self.key = str(query.key_expr)
        self.payload = query.payload.to_bytes() if query.payload is not None else b""

    def reply(self, payload: bytes) -> None:
        try:
            self._query.reply(self.key, payload)
        finally:
            self._query.drop()

    def reply_error(self, message: str) -> None:
        try:
            self._query.reply_err(message.encode())
        finally:
            self._query.drop()


class _ZenohPending(PendingQuery):
    def __init__(self, handler: Any) -> None:
        self._handler = handler
        self._replies: list[bytes] = []
        self._done = False

    def poll(self) -> list[bytes] | None:
        if self._done:
            return list(self._replies)
        while True:
            try:
                reply = self._handler.try_recv()
            except zenoh.ZError:  # channel closed: all replies in (or timed out)
                self._done = True
                return list(self._replies)
            if reply is None:
                return None
            if reply.ok is not None:
                self._replies.append(reply.ok.payload.to_bytes())


class _ZenohToken(Token):
    def __init__(self, token: Any) -> None:
        self._token: Any = token

    def undeclare(self) -> None:
        if self._token is not None:
            with contextlib.suppress(zenoh.ZError):
                self._token.undeclare()
            self._token = None


class _Doorbell:
    """What a pump rings when it delivered something and the main loop sleeps on, with a
    timeout. A C-level queue holding at most one ring: waking through it costs about a third of
    what a ``threading.Event`` does (a Python-level condition and a lock allocated per wait),
    which one agent process pays every tick (``docs/runtime.md``, "Where a tick goes").

    A ring while nobody waits is kept for the next wait (it returns at once); rings before the
    next wait collapse into one. The owner drains its subscriptions after every wait, so a ring
    that comes while the flag is still up (between the wake and the drain) loses nothing: its
    item was pushed before it rang, and the drain that follows takes it."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[None] = queue.SimpleQueue()
        self._rung = False

    def ring(self) -> None:
        if not self._rung:
            self._rung = True
            self._queue.put(None)

    def wait(self, timeout: float) -> None:
        try:
            if timeout > 0:
                self._queue.get(timeout=timeout)
            else:
                self._queue.get_nowait()
        except queue.Empty:
            return
        self._rung = False


class ZenohTransport(Transport):
    """A :class:`Transport` over one Zenoh session (see the module docstring)."""

    def __init__(self, config: zenoh.Config, *, ring: int = 256) -> None:
        self._session = zenoh.open(config)
        self._ring = ring
        self._doorbell = _Doorbell()
        self._publishers: dict[tuple[str, bool], Any] = {}
        self._threads: list[threading.Thread] = []
        self._tokens: list[_ZenohToken] = []
        self._declared: list[Any] = []  # queryables and liveliness subscribers
        self._closed = False
        self._lock = threading.Lock()

    # -- pumps
    def _pump(self, handler: Any, push: Any, convert: Any) -> None:
        """``handler`` is the channel's receiving end (``subscriber.handler``): receiving from it
        does not borrow the subscriber, so that the subscriber can be undeclared meanwhile
        (which closes the channel and ends this pump)."""

        def run() -> None:
            while True:
                try:
                    item = handler.recv()
                except Exception:  # the session closed: the channel is empty and closed
                    return
                try:
                    push(convert(item))
                except Exception:  # a conversion failure must not end the pump
                    continue
                self._doorbell.ring()

        th = threading.Thread(target=run, name="zenoh-pump", daemon=True)
        th.start()
        self._threads.append(th)

    # -- Transport
    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        if self._closed:
            return
        self._publisher(key, droppable).put(payload)

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        sub = Subscription(capacity)
        zs = self._session.declare_subscriber(
            key_expr, zenoh.handlers.RingChannel(max(capacity, self._ring))
        )
        self._pump(zs.handler, sub.push, lambda s: Received(str(s.key_expr), s.payload.to_bytes()))

        def undeclare() -> None:
            with contextlib.suppress(zenoh.ZError):
                zs.undeclare()  # type: ignore[no-untyped-call]

        sub.on_close = undeclare
        return sub

    def _publisher(self, key: str, droppable: bool = False) -> Any:
        pub = self._publishers.get((key, droppable))
        if pub is None:
            cc = zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
            pub = self._session.declare_publisher(key, congestion_control=cc)
            self._publishers[(key, droppable)] = pub
        return pub

    def has_subscribers(self, key: str) -> bool:
        if self._closed:
            return False
        # the droppable publisher: what is asked about is what the world sends droppable
        return bool(self._publisher(key, droppable=True).matching_status.matching)

    def serve(self, key: str, capacity: int = 1024) -> Queryable:
        q = Queryable(capacity)
        zq = self._session.declare_queryable(key, zenoh.handlers.RingChannel(capacity))
        self._declared.append(zq)  # dropping the object would undeclare it
        self._pump(zq.handler, q.push, _ZenohQuery)
        return q

    def query(self, key: str, payload: bytes, timeout: float) -> PendingQuery:
        handler = self._session.get(
            key,
            zenoh.handlers.FifoChannel(16),
            payload=payload,
            timeout=timeout,
            target=zenoh.QueryTarget.ALL,
        )
        return _ZenohPending(handler)

    def declare_token(self, key: str) -> Token:
        tok = _ZenohToken(self._session.liveliness().declare_token(key))
        self._tokens.append(tok)
        return tok

    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        sub = LivelinessSubscription()
        zs = self._session.liveliness().declare_subscriber(
            key_expr, zenoh.handlers.RingChannel(self._ring), history=history
        )
        self._declared.append(zs)  # dropping the object would undeclare it
        self._pump(
            zs.handler,
            sub.push,
            lambda s: LivelinessChange(str(s.key_expr), s.kind == zenoh.SampleKind.PUT),
        )
        return sub

    def wait(self, timeout: float) -> None:
        self._doorbell.wait(timeout)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for tok in self._tokens:
            tok.undeclare()
        try:
            self._session.close()  # type: ignore[no-untyped-call]
        finally:
            for th in self._threads:
                th.join(timeout=2.0)


def _where(options: ZenohOptions, role: Role) -> str:
    eps = options.connect or options.listen
    if eps:
        return ", ".join(eps)
    if options.config_file:
        return f"the endpoints of {options.config_file}"
    return DEFAULT_ROUTER_ENDPOINT if role == "router" else DEFAULT_ENDPOINT


def open_session(options: ZenohOptions, role: Role) -> Any:
    """Open a bare Zenoh session for ``role`` (used by ``swarm router``); a bad endpoint or
    an unreachable router is an :class:`InputError`."""
    conf = zenoh_config(options, role)
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise _open_error(options, role, _mode(options, role, conf), exc) from None


class RouterUnreachable(InputError):
    """A client found no router at its endpoints within its give-up time."""


def _zenoh_reason(exc: Exception) -> str:
    """Zenoh's error text without its source location."""
    return str(exc).split(" at /", 1)[0].strip()


def _open_error(options: ZenohOptions, role: Role, mode: str, exc: Exception) -> InputError:
    where = _where(options, role)
    reason = _zenoh_reason(exc)
    if mode == "client" and "connect" in reason.lower():
        fix = "start `swarm router` there first, or check the address, port and firewall"
        if any(ep.startswith("tls/") for ep in options.connect) or options.tls_ca:
            fix += "; for tls/: the CA (--tls-ca) must have signed the router's certificate, "
            fix += "whose names must include the host in the endpoint"
        if options.user:
            fix += "; check SWARM_USER/SWARM_PASSWORD against the router's dictionary"
        return RouterUnreachable(
            f"router not reachable at {where} within {options.give_up:g} s ({reason})",
            field="--connect",
            fix=fix,
        )
    return InputError(
        f"cannot open a zenoh session ({reason})",
        field="--listen/--connect",
        fix=f"check the endpoints ({where}); is another world already listening there?",
    )


def open_transport(options: ZenohOptions, role: Role) -> ZenohTransport:
    """Open a :class:`ZenohTransport` for ``role``.

    Raises :class:`RouterUnreachable` when a client finds no router within ``options.give_up``
    seconds (the caller decides what that means: ``swarm agent`` exits 3, other commands 2),
    :class:`InputError` for any other endpoint or configuration that cannot be opened."""
    conf = zenoh_config(options, role)
    try:
        return ZenohTransport(conf)
    except zenoh.ZError as exc:
        raise _open_error(options, role, _mode(options, role, conf), exc) from None
