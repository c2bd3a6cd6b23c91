"""``swarm agent-host``: K agents of a scenario in one OS process (:mod:`swarm.agent.host`)."""

from __future__ import annotations

import argparse
import os
import signal
from typing import TYPE_CHECKING, Any

from swarm.core.errors import EXIT_NOT_ARRIVED, InputError

if TYPE_CHECKING:
    from swarm.scenario.spec import AgentSpec, Scenario

__all__ = ["main", "pick_agents", "register"]


def register(subparsers: Any) -> None:
    """Add ``swarm agent-host`` to ``subparsers``."""
    from swarm.cli.options import add_name_argument, add_zenoh_arguments

    p = subparsers.add_parser(
        "agent-host",
        help="run several agents of a scenario in one process (simulations of many agents)",
        description="Run the agents --agents of --scenario in this one process, each with its "
        "own subscriptions, liveliness token, controller and command key (they share the "
        "process and its Zenoh session). Each starts when the world announces it due (or at "
        "once with --now) and is dropped when the world schedules its failure. Exit 0 when "
        "every hosted agent arrived, 3 otherwise (the reasons on stderr), 2 bad input.",
    )
    p.add_argument("--scenario", metavar="S.toml", required=True, help="the scenario file")
    p.add_argument(
        "--agents",
        default="all",
        metavar="IDS",
        help="agents to host: ids and 1-based index ranges, comma-separated (a1,a7,10-19), or "
        "all (default)",
    )
    add_name_argument(p)
    p.add_argument(
        "--now", action="store_true", help="start every agent at once, not on the schedule"
    )
    p.add_argument(
        "--connect-timeout", type=float, default=30.0, help="give up finding the world after S s"
    )
    net = p.add_argument_group("network impairment (what each hosted agent receives)")
    net.add_argument("--net-delay", type=float, default=0.0, metavar="MS", help="delay [ms]")
    net.add_argument("--net-jitter", type=float, default=0.0, metavar="MS", help="jitter [ms]")
    net.add_argument("--net-loss", type=float, default=0.0, metavar="P", help="loss probability")
    net.add_argument("--seed", type=int, default=0, help="seed of the impairment (0)")
    p.add_argument(
        "--no-compensation", action="store_true", help="do not compensate the age of the data"
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=main)


def pick_agents(scenario: Scenario, text: str) -> list[AgentSpec]:
    """The agents of ``scenario`` named by ``text`` (see ``--agents``), in scenario order."""
    agents = list(scenario.agents)
    if text.strip() == "all":
        return agents
    by_id = {a.id: k for k, a in enumerate(agents)}
    chosen: set[int] = set()
    for part in (x.strip() for x in text.split(",") if x.strip()):
        if part in by_id:
            chosen.add(by_id[part])
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise InputError(
                f"no agent {part!r} in the scenario", field="--agents",
                fix="give agent ids or 1-based indices (ranges like 3-9), comma-separated",
            ) from None  # fmt: skip
        if not 1 <= first <= last <= len(agents):
            raise InputError(
                f"{part!r} is outside 1-{len(agents)}", field="--agents",
                fix=f"the scenario has {len(agents)} agents",
            )  # fmt: skip
        chosen.update(range(first - 1, last))
    return [agents[k] for k in sorted(chosen)]


def main(args: argparse.Namespace) -> int:
    """Host the agents of ``args`` until every one is done."""
    import sys

    from swarm.agent.host import AgentHost
    from swarm.agent.process import AgentConfig, AgentProcess
    from swarm.cli.options import zenoh_options
    from swarm.scenario.loader import load_scenario
    from swarm.transport.base import Transport
    from swarm.transport.impaired import ImpairedTransport, NetImpairment, impairment_rng
    from swarm.transport.shared import SharedTransport
    from swarm.transport.zenoh import RouterUnreachable, open_transport

    try:
        impairment = NetImpairment(args.net_delay, args.net_jitter, args.net_loss)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if not args.connect_timeout > 0:
        raise InputError("must be > 0", field="--connect-timeout")
    scenario = load_scenario(args.scenario, check_map=False)
    specs = pick_agents(scenario, args.agents)
    if not specs:
        raise InputError("no agents to host", field="--agents", file=args.scenario)
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        shared = SharedTransport(open_transport(zenoh_options(args), "agent"))
    except RouterUnreachable as exc:
        print(f"swarm agent-host: {exc}", file=sys.stderr)
        return EXIT_NOT_ARRIVED

    def make(spec: AgentSpec, view: Transport) -> AgentProcess:
        config = AgentConfig.from_spec(
            spec, world=args.name, pid=os.getpid(), connect_timeout=args.connect_timeout,
            compensation=not args.no_compensation,
        )  # fmt: skip
        if impairment.active:
            view = ImpairedTransport(view, impairment, impairment_rng(args.seed, spec.id))
        return AgentProcess(config, view)

    host = AgentHost(shared, args.name, specs, make, now=args.now)
    try:
        code = host.run(lambda: stop["flag"])
    finally:
        shared.close()
    print(f"swarm agent-host: {sum(c == 0 for c in host.codes.values())} of {len(specs)} agents "
          f"arrived", file=sys.stderr)  # fmt: skip
    return code
