"""``swarm view``'s loop: observer -> model -> frames for the browsers (and Foxglove).

:func:`run_view` drains the world's messages (:class:`~swarm.view.observer.LiveObserver`) as they
arrive and, at most ``fps`` times per second, makes one frame that every browser shares
(:class:`~swarm.view.server.ViewServer`). The view is a subscriber only: nothing it does (a slow
browser, many agents) makes the world wait.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from swarm.results.style import STATUS_COLOURS
from swarm.results.webpage import render_page
from swarm.transport.base import Transport
from swarm.view.model import LiveModel
from swarm.view.observer import LiveObserver
from swarm.view.server import ViewServer

__all__ = ["ViewConfig", "live_page", "run_view"]


@dataclass(frozen=True)
class ViewConfig:
    """``world`` to watch; the page on ``host:port`` (0 = any free port); ``fps`` frames per
    second at most [Hz]; ``foxglove_port`` a Foxglove WebSocket server too (``None``: none)."""

    world: str
    host: str = "127.0.0.1"
    port: int = 8765
    fps: float = 10.0
    foxglove_port: int | None = None


def live_page(world: str) -> str:
    """The HTML of the live page (everything inlined)."""
    data = {"world": world, "colours": STATUS_COLOURS}
    return render_page("live.html", f"swarm view · {world}", ["view.js", "live.js"], data)


def run_view(
    config: ViewConfig,
    transport: Transport,
    should_stop: Callable[[], bool] = lambda: False,
    on_ready: Callable[[ViewServer, int | None], None] | None = None,
) -> None:
    """Serve the live view of ``config.world`` until ``should_stop()``; ``on_ready(server,
    foxglove_port)`` is called once the page is served."""
    model = LiveModel(config.world)
    observer = LiveObserver(transport, config.world, model)
    server = ViewServer(config.host, config.port, live_page(config.world))
    fox = None
    try:
        if config.foxglove_port is not None:
            from swarm.view.foxglove_live import FoxgloveLive

            fox = FoxgloveLive(model, config.host, config.foxglove_port)
        if on_ready is not None:
            on_ready(server, fox.port if fox is not None else None)
        period = 1.0 / config.fps
        next_frame = time.monotonic()
        sent_paths, sent_map = -1, -1
        while not should_stop():
            observer.poll()
            mono = time.monotonic()
            if mono >= next_frame:
                next_frame = max(next_frame + period, mono)
                paths = model.paths_message() if model.paths_version != sent_paths else None
                maps = model.map_message() if model.map_version != sent_map else None
                sent_paths, sent_map = model.paths_version, model.map_version
                server.publish(model.frame(time.time()), paths, maps)
                if fox is not None:
                    fox.update()
            transport.wait(max(0.0, min(0.05, next_frame - time.monotonic())))
    finally:
        if observer.drops.total:
            logging.getLogger(__name__).warning("dropped bad messages %s", observer.drops.counts)
        server.close()
        if fox is not None:
            fox.close()
