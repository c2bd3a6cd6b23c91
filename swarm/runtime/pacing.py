"""Start many processes without a storm: at most a few at a time in their start-up.

An agent process spends its first few tenths of a second of CPU importing, connecting, planning;
a hundred started at once on two cores starve each other (and the world) for many seconds.
:class:`StartQueue` lets at most ``limit`` processes be *starting* at once: a process is
starting from its launch until the world has its first spawn request (a ``schedule`` event
``requested``; or ``spawned``), or ``timeout`` [s] passed; the next one waits in order.
Together with the world holding its clock until the agents due at the start are ready
(lockstep always, realtime at the start), the pace costs start-up time, never simulated time.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable

__all__ = ["StartQueue", "default_limit"]


def default_limit() -> int:
    """Processes starting at once: twice the cores (a start-up also waits on the network)."""
    return max(2, 2 * (os.cpu_count() or 1))


class StartQueue:
    """Launch processes in order, at most ``limit`` starting at once (module docstring).

    ``launch(name)`` starts process ``name``; :meth:`spawned` tells that one of its agents
    has a body; :meth:`pump` launches what may start now."""

    def __init__(
        self,
        launch: Callable[[str], None],
        limit: int | None = None,
        timeout: float = 15.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.launch = launch
        self.limit = limit or default_limit()
        self.timeout = timeout
        self.clock = clock
        self._waiting: deque[str] = deque()
        self._queued: set[str] = set()
        self._starting: dict[str, float] = {}
        self.launched: list[str] = []

    def want(self, name: str) -> None:
        """Process ``name`` should run (ignored when already queued or launched)."""
        if name not in self._queued:
            self._queued.add(name)
            self._waiting.append(name)

    def spawned(self, name: str) -> None:
        """Process ``name`` asked for a body (or has one): it is past its start-up."""
        self._starting.pop(name, None)

    def pump(self) -> None:
        """Launch the next processes while fewer than ``limit`` are starting."""
        now = self.clock()
        for name, since in list(self._starting.items()):
            if now - since > self.timeout:
                del self._starting[name]
        while self._waiting and len(self._starting) < self.limit:
            name = self._waiting.popleft()
            self._starting[name] = now
            self.launched.append(name)
            self.launch(name)

    @property
    def starting(self) -> int:
        """Processes in their start-up now."""
        return len(self._starting)
