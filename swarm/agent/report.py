"""How an agent process ended, said on stderr: :func:`report_exit` (used by
:func:`swarm.agent.process.run_agent` and the agent host)."""

from __future__ import annotations

import json
import logging
from typing import Any

import numpy as np

from swarm.core.errors import EXIT_OK

__all__ = ["report_exit"]

log = logging.getLogger("swarm.agent.process")  # the logger the benchmarks and tests read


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
                 "tile_changes": view.changes if view is not None else 0}  # fmt: skip
        log.info("swarm-agent-stats %s", json.dumps(stats))
    if code != EXIT_OK:  # the reason on stderr (docs/contract.md), also with --quiet
        log.warning("swarm agent %s: %s", aid, agent.reason)
    return code
