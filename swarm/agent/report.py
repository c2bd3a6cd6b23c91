"""How an agent process ended, said on stderr: :func:`report_exit` (used by
:func:`swarm.agent.process.run_agent` and the agent host)."""

from __future__ import annotations

import json
import logging
from typing import Any

import numpy as np

from swarm.core.errors import EXIT_OK

__all__ = ["TickCpu", "report_exit"]

log = logging.getLogger("swarm.agent.process")  # the logger the benchmarks and tests read


class TickCpu:
    """The CPU [s] an agent's own thread spends on the parts of its ticks (``time.thread_time``:
    what this thread ran, not what Zenoh's threads or other agents of a host ran), summed over
    its life and reported per answered tick (``swarm-agent-stats`` ``cpu_ms``): ``receive``
    (draining and decoding the states, every poll), ``control`` (the controller's command),
    ``send`` (encoding and publishing the command) and ``other`` (the rest of a tick: peers,
    prediction, the path watch). What a tick costs in the running system, on its caches, which
    a benchmark of one tick back to back does not show (``docs/runtime.md``)."""

    PARTS = ("receive", "control", "send", "other")

    def __init__(self) -> None:
        self.sums = dict.fromkeys(self.PARTS, 0.0)
        self.ticks = 0

    def add(self, part: str, seconds: float) -> None:
        self.sums[part] += seconds

    def per_tick_ms(self) -> dict[str, float]:
        """Milliseconds per answered tick for each part and in ``total`` (empty before one)."""
        if not self.ticks:
            return {}
        out = {k: round(1e3 * v / self.ticks, 4) for k, v in self.sums.items()}
        out["total"] = round(sum(out.values()), 4)
        return out


def report_exit(agent: Any, code: int) -> int:
    """Say on stderr how ``agent`` ended: bad messages dropped, impairment, data ages, the
    reason when it did not arrive, and one ``swarm-agent-stats {json}`` line (ticks answered,
    state messages and bytes received, uncovered ticks, tile subscription changes: what the
    benchmarks read). Returns ``code``."""
    from swarm.agent.process import AgentProcess  # loaded already: it calls this

    aid = agent.config.id
    if agent.drops.total:
        log.warning(f"agent {aid}: dropped {agent.drops.total} bad messages {agent.drops.counts}")
    lost = getattr(agent.transport, "lost", None)
    if lost is not None:
        got = getattr(agent.transport, "delivered", 0)
        log.info(f"agent {aid}: impairment delivered {got}, lost {lost}")
    if agent.ages and max(agent.ages) > 0:
        ages = np.array(agent.ages) * 1e3
        log.info(f"agent {aid}: data age median {np.median(ages):.0f} ms, p99 "
                 f"{np.percentile(ages, 99):.0f} ms")  # fmt: skip
    if isinstance(agent, AgentProcess):  # the line the benchmarks read from the agent's log
        msgs, nbytes = agent.traffic()
        view = agent._view
        stats = {"id": aid, "ticks": agent.ticks_answered, "msgs": msgs, "bytes": nbytes,
                 "coverage_short": agent.coverage_short,
                 "tile_changes": view.changes if view is not None else 0,
                 "cpu_ms": agent.cpu.per_tick_ms()}  # fmt: skip
        log.info("swarm-agent-stats %s", json.dumps(stats))
    if code != EXIT_OK:  # the reason on stderr (docs/contract.md), also with --quiet
        log.warning("swarm agent %s: %s", aid, agent.reason)
    return code
