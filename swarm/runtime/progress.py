"""Progress of long jobs on stderr: ``swarm run``'s simulated time, every ``swarm bench``'s runs.

One helper for all of them::

    from swarm.runtime.progress import Progress

    with Progress(len(tasks), "bench scenarios", unit="runs") as bar:
        for task in tasks:
            row = run(task)
            bar.advance(note=f"{task.name}: {row['arrived']}/{row['total']}")

On a terminal it is a rich bar (count, percentage, elapsed, time left, the last note); otherwise
(CI, a log file) one plain line per ``advance`` -- or at most one every ``every`` seconds with
``every > 0`` -- such as ``bench scenarios: 12/120 runs (10%), 1m20s elapsed, about 12m left:
circle16 dipole-flow seed 3 16/16``. ``enabled=False`` prints nothing.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``42s``, ``3m05s``, ``1h02m``."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class Progress:
    """Progress towards ``total`` (in ``unit``) of a job called ``label`` (see the module
    docstring). ``terminal``: force the bar on or off (default: whether ``stream`` is a tty)."""

    def __init__(
        self,
        total: float,
        label: str,
        *,
        unit: str = "runs",
        enabled: bool = True,
        every: float = 0.0,
        stream: TextIO | None = None,
        terminal: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total = float(total)
        self.label = label
        self.unit = unit
        self.enabled = enabled
        self.every = every
        self.stream = stream if stream is not None else sys.stderr
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.terminal = tty if terminal is None else terminal
        self.clock = clock
        self.completed = 0.0
        self.note = ""
        self._start = clock()
        self._last_line = -float("inf")
        self._bar: Any = None
        self._task: Any = None

    # ------------------------------------------------------------------ context
    def __enter__(self) -> Progress:
        self._start = self.clock()
        if self.enabled and self.terminal:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            whole = self.unit.startswith("s ") or self.total < 1000
            fmt = "{task.completed:.0f}/{task.total:.0f}" if whole else "{task.completed:.1f}"
            self._bar = RichProgress(
                TextColumn("[bold]{task.description}"), BarColumn(),
                TextColumn(f"{fmt} {self.unit}"), TimeElapsedColumn(),
                TextColumn("left"), TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                console=Console(file=self.stream), transient=True,
            )  # fmt: skip
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, note="")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    # ------------------------------------------------------------------ progress
    def advance(self, amount: float = 1.0, note: str = "") -> None:
        """``amount`` more done (one run by default); ``note`` says what was just done."""
        self.update(self.completed + amount, note)

    def update(self, completed: float, note: str = "") -> None:
        """``completed`` done so far (e.g. simulated seconds)."""
        self.completed = min(float(completed), self.total) if self.total > 0 else completed
        if note:
            self.note = note
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=self.completed, note=self.note)
            return
        now = self.clock()
        done = self.total > 0 and self.completed >= self.total
        if self.every > 0 and now - self._last_line < self.every and not done:
            return
        self._last_line = now
        print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float | None = None) -> str:
        """The plain progress line."""
        now = self.clock() if now is None else now
        elapsed = now - self._start
        if self.total > 0:
            share = self.completed / self.total
            count = (f"{self.completed:.0f}/{self.total:.0f}" if self.total < 1000
                     and float(self.completed).is_integer() else
                     f"{self.completed:.1f}/{self.total:.0f}")  # fmt: skip
            text = f"{self.label}: {count} {self.unit} ({share:.0%}), "
            text += f"{format_duration(elapsed)} elapsed"
            if 0 < share < 1:
                text += f", about {format_duration(elapsed * (1 - share) / share)} left"
        else:
            text = f"{self.label}: {self.completed:g} {self.unit}, {format_duration(elapsed)}"
        return f"{text}: {self.note}" if self.note else text
