"""The driver of a real world process: :func:`serve` polls a
:class:`~world.process.WorldProcess` until its run ends, sleeping in the transport between polls."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from swarm.results.record import RunRecord
    from world.process import WorldProcess

__all__ = ["serve"]

log = logging.getLogger("world.process")


def serve(process: WorldProcess, should_stop: Callable[[], bool] = lambda: False) -> RunRecord:
    """Drive ``process`` until its run ends or ``should_stop()``; returns its record.

    The loop sleeps in ``transport.wait`` between polls (no busy waiting)."""
    try:
        while process.poll():
            if should_stop():
                process.stop("stopped by a signal")
                break
            process.transport.wait(process.next_wakeup())
        return process.record()
    finally:
        if process.drops.total:
            log.warning("dropped %d bad messages %s", process.drops.total, process.drops.counts)
