"""``swarm agent``: one agent process that asks a running world for a body.

The agent is given by ``--start``/``--goal`` (and ``--id``, ``--radius``, ``--max-speed``), or
by ``--scenario S.toml --slot auto|N|ID``: one of the scenario's agents, claimed so that
identical processes (scaled container replicas) pick distinct ones (:mod:`swarm.agent.slots`).
Options given explicitly win over the scenario's agent.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
from typing import TYPE_CHECKING, Any

from swarm.core.errors import EXIT_NOT_ARRIVED, InputError

if TYPE_CHECKING:
    from swarm.agent.process import AgentConfig
    from swarm.scenario.spec import AgentSpec

__all__ = ["main", "register"]

log = logging.getLogger(__name__)

DEFAULT_RADIUS = 0.3
DEFAULT_MAX_SPEED = 1.0


def _pair(text: str) -> tuple[float, float]:
    try:
        return finite_pair(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(subparsers: Any) -> None:
    """Add ``swarm agent`` to ``subparsers``."""
    from swarm.cli.helptext import controller_help
    from swarm.cli.options import add_name_argument, add_zenoh_arguments

    p = subparsers.add_parser(
        "agent",
        help="run one agent process (asks the world NAME for a body)",
        description="Run one agent: ask the world for a body, plan with Theta*, drive to the "
        "goal. Give --start and --goal, or --scenario (the agent of one of its slots; explicit "
        "options win over the slot's). Exit 0 arrived; 3 not arrived, with the reason on "
        "stderr (spawn refused, no path, world gone, router not reachable, no free slot); "
        "2 bad option or scenario.",
    )
    p.add_argument("--start", type=_pair, metavar="X,Y", help="start [m, world frame]")
    p.add_argument("--goal", type=_pair, metavar="X,Y", help="goal [m, world frame]")
    p.add_argument(
        "--id", default=None, help="agent id (default: agent-<pid>; not with --scenario)"
    )
    p.add_argument("--radius", type=float, default=None, help=f"disc radius [m] ({DEFAULT_RADIUS})")
    p.add_argument(
        "--max-speed", type=float, default=None, help=f"speed limit [m/s] ({DEFAULT_MAX_SPEED})"
    )
    p.add_argument(
        "--controller", default="", help=controller_help("the world's, else dipole-flow")
    )
    add_name_argument(p)
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="give up finding the world (or its router) after S s, exit 3 (30)",
    )
    p.add_argument(
        "--world-gone-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="when the world is gone, wait S s for it to come back, then exit 3 (30)",
    )
    p.add_argument(
        "--world-timeout",
        type=float,
        default=None,
        metavar="S",
        help="no state for S s while the world's liveliness token is there also counts as "
        "'world gone' (10; the token vanishing counts at once)",
    )
    sc = p.add_argument_group("scenario slot (an agent of a scenario the world runs)")
    sc.add_argument("--scenario", metavar="S.toml", help="take the agent from this scenario")
    sc.add_argument(
        "--slot",
        default=None,
        help="auto (claim a free one; default), a 1-based agent index or an agent id; "
        "env SWARM_SLOT",
    )
    sc.add_argument(
        "--observe",
        type=float,
        default=1.0,
        metavar="S",
        help="seconds each claim step watches the other processes' claims (1.0)",
    )
    net = p.add_argument_group("network impairment (what this agent receives)")
    net.add_argument("--net-delay", type=float, default=0.0, metavar="MS", help="delay [ms] (0)")
    net.add_argument(
        "--net-jitter", type=float, default=0.0, metavar="MS", help="uniform jitter [ms] (0)"
    )
    net.add_argument(
        "--net-loss", type=float, default=0.0, metavar="P", help="loss probability (0)"
    )
    net.add_argument("--seed", type=int, default=0, help="seed of the impairment (0)")
    p.add_argument(
        "--no-compensation",
        action="store_true",
        help="do not predict itself and its peers by the age of their data (for benchmarks)",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=main)


def _check_options(args: argparse.Namespace) -> None:
    """Raise :class:`InputError` for a combination of options that names no agent."""
    from swarm.wire import keys

    if args.scenario is None:
        if args.slot is not None:
            raise InputError(
                "--slot needs --scenario",
                field="--slot",
                fix="add --scenario S.toml, or give --start and --goal instead",
            )
        missing = [o for o, v in (("--start", args.start), ("--goal", args.goal)) if v is None]
        if missing:
            raise InputError(
                f"missing {' and '.join(missing)}",
                field="--start/--goal",
                fix="give both --start X,Y and --goal X,Y, or --scenario S.toml [--slot auto]",
            )
    elif args.id is not None:
        raise InputError(
            "--id cannot be combined with --scenario",
            field="--id",
            fix="the id is the slot's: use --slot ID to pick that agent",
        )
    try:
        if args.id is not None:
            keys.check_name("--id", args.id)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if args.radius is not None and not args.radius > 0:
        raise InputError(f"must be > 0, got {args.radius:g}", field="--radius")
    if args.max_speed is not None and not args.max_speed >= 0:
        raise InputError(f"must be >= 0, got {args.max_speed:g}", field="--max-speed")
    timeouts = (args.connect_timeout, args.world_gone_timeout, args.observe)
    if not all(t > 0 for t in timeouts) or (args.world_timeout or 1.0) <= 0:
        raise InputError(
            "must be > 0", field="--connect-timeout/--world-gone-timeout/--world-timeout/--observe"
        )
    if args.controller:
        from swarm.control.registry import available_controllers

        if args.controller not in available_controllers():
            raise InputError(
                f"unknown controller {args.controller!r}",
                field="--controller",
                fix=f"use one of {', '.join(available_controllers())}",
            )


def _config(
    args: argparse.Namespace, spec: AgentSpec | None, connect_timeout: float
) -> AgentConfig:
    """The agent of ``args``, completed from the scenario agent ``spec`` (explicit options win)."""
    from swarm.agent.process import AgentConfig

    def pick(given: Any, from_spec: Any, default: Any) -> Any:
        if given is not None:
            return given
        return from_spec if spec is not None else default

    pid = os.getpid()
    extra = {} if args.world_timeout is None else {"world_timeout": args.world_timeout}
    return AgentConfig(
        id=spec.id if spec is not None else args.id or f"agent-{pid}",
        start=pick(args.start, spec and spec.start, None),
        goal=pick(args.goal, spec and spec.goal, None),
        radius=float(pick(args.radius, spec and spec.radius, DEFAULT_RADIUS)),
        max_speed=float(pick(args.max_speed, spec and spec.max_speed, DEFAULT_MAX_SPEED)),
        controller=args.controller,
        world=args.name,
        pid=pid,
        connect_timeout=connect_timeout,
        world_gone_timeout=args.world_gone_timeout,
        compensation=not args.no_compensation,
        **extra,
    )


def main(args: argparse.Namespace) -> int:
    """Run the agent of ``args``; returns its exit status (``docs/contract.md``: 0 arrived, 3 not
    arrived with the reason on stderr; bad input raises :class:`InputError`, exit 2)."""
    import sys

    from swarm.agent.process import AgentProcess, run_agent
    from swarm.cli.options import describe_session, zenoh_options
    from swarm.transport.base import Transport
    from swarm.transport.impaired import ImpairedTransport, NetImpairment, impairment_rng
    from swarm.transport.zenoh import RouterUnreachable, open_transport

    _check_options(args)
    try:
        impairment = NetImpairment(args.net_delay, args.net_jitter, args.net_loss)
    except ValueError as exc:
        raise InputError(str(exc), field="--net-delay/--net-jitter/--net-loss") from None
    scenario = None
    slot = args.slot or os.environ.get("SWARM_SLOT") or "auto"
    if args.scenario is not None:
        from swarm.agent.slots import pick_slot
        from swarm.scenario.loader import load_scenario

        # The world checks starts and goals against the map; the agent gets the map from it.
        scenario = load_scenario(args.scenario, check_map=False)
        if not scenario.agents:
            raise InputError(
                "the scenario has no agents",
                file=args.scenario,
                field="--scenario",
                fix="add [[agents]] or [[groups]], or give --start and --goal",
            )
        if slot != "auto":
            pick_slot(scenario, slot)
    options = zenoh_options(args)
    who = args.id or (f"slot {slot} of {args.scenario}" if scenario else f"agent-{os.getpid()}")
    where = describe_session(options, "agent")
    log.info(
        f"agent {who}: waiting for world {args.name!r} ({where}), up to {args.connect_timeout:g} s"
    )
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def wrap(transport: Transport, agent_id: str) -> Transport:
        if not impairment.active:
            return transport
        return ImpairedTransport(transport, impairment, impairment_rng(args.seed, agent_id))

    try:
        if scenario is None:
            config = _config(args, None, args.connect_timeout)
            transport = wrap(open_transport(options, "agent"), config.id)
            return run_agent(AgentProcess(config, transport), lambda: stop["flag"])
        from swarm.agent.slots import run_slot_agent

        def make_agent(spec: AgentSpec, transport: Transport, timeout: float) -> AgentProcess:
            config = _config(args, spec, timeout)
            return AgentProcess(config, wrap(transport, config.id))

        return run_slot_agent(
            scenario,
            slot,
            lambda: open_transport(options, "agent"),
            world=args.name,
            connect_timeout=args.connect_timeout,
            observe=args.observe,
            should_stop=lambda: stop["flag"],
            make_agent=make_agent,
        )
    except RouterUnreachable as exc:  # for an agent: "could not arrive", not bad input
        print(f"swarm agent: {exc}", file=sys.stderr)
        return EXIT_NOT_ARRIVED


def finite_pair(text: str) -> tuple[float, float]:
    """Parse ``"X,Y"`` [m] into two finite floats; ``ValueError`` otherwise."""
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"expected X,Y, got {text!r}")
    x, y = float(parts[0]), float(parts[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"expected finite X,Y, got {text!r}")
    return (x, y)
