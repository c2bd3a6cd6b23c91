"""An agent's view of a changing map, and when it plans again (the paper's rule: Theta* reruns
only when the static map changes significantly).

:class:`MapFollower` keeps the agent's copy of the map at the world's version: a
:class:`~swarm.wire.mapedit.MapChange` one version ahead is applied as a diff (the same
rectangles, the same cells: :func:`swarm.core.edits.apply_edit`); a stale or repeated one is
ignored; one that skips a version (a lost sample) or replaces the whole map makes the agent ask
the map queryable for the current version.

:meth:`MapFollower.decide` says whether a change matters to the path: a new obstacle that cuts
the corridor of what is left of the path (radius + :data:`CORRIDOR_MARGIN`) means a replan; a
removed one may shorten the route, so the agent plans and switches only when the new path is
clearly shorter (:func:`swarm.planning.replan.worth_switching`); anything else costs nothing.

:meth:`PathKeeper.watch` plans again around robots parked in the way when the agent makes no
progress (:mod:`swarm.agent.parked`); their discs stay temporary obstacles of every later plan
until the robot is seen to move.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from swarm.agent.parked import ParkedWatch
from swarm.core.edits import MapEdit, apply_edit
from swarm.core.grid import OccupancyGrid
from swarm.planning.around import Disc
from swarm.planning.replan import corridor_touched, remaining_path
from swarm.wire.mapedit import MapChange

__all__ = ["CORRIDOR_MARGIN", "Decision", "MapFollower", "PathKeeper", "Planned", "plan_timed"]

log = logging.getLogger(__name__)

CORRIDOR_MARGIN = 0.1
"""[m] beyond its radius, the half-width of the corridor an agent's path needs."""

LOOK_PERIOD = 0.25
"""[s, simulated] how often :meth:`PathKeeper.watch` measures the progress along the path (being
stuck is a matter of seconds: ``stuck_time``)."""

Decision = Literal["keep", "replan", "shortcut"]


@dataclass
class Planned:
    """A plan and what it cost: ``path`` (a :class:`~swarm.planning.thetastar.Path`) or
    ``None`` with ``error``; ``seconds`` [s, CPU of this process]."""

    path: object | None
    error: str
    seconds: float


def plan_timed(
    grid: OccupancyGrid,
    radius: float,
    start: tuple[float, float],
    goal: tuple[float, float],
    discs: tuple[Disc, ...] = (),
) -> Planned:
    """Theta* from ``start`` to ``goal`` on ``grid`` inflated by ``radius``, timed; ``discs``
    (parked robots) as temporary obstacles (:func:`swarm.planning.around.plan_around`)."""
    from swarm.planning.around import plan_around
    from swarm.planning.thetastar import NoPathError, ThetaStar

    t0 = time.process_time()
    try:
        if discs:
            path = plan_around(grid, radius, start, goal, discs)
        else:
            path = ThetaStar(grid, radius).plan(start, goal)
    except (NoPathError, ValueError) as exc:  # the planner's message names start and goal
        why = str(exc) if isinstance(exc, NoPathError) else f"no path: {exc}"
        return Planned(None, why, time.process_time() - t0)
    return Planned(path, "", time.process_time() - t0)


class MapFollower:
    """The agent's copy of the world's map, version by version."""

    def __init__(self, grid: OccupancyGrid, version: int, radius: float) -> None:
        self.grid = grid
        self.version = version
        self.radius = radius
        self.ignored = 0  # stale or repeated changes

    def take(self, change: MapChange) -> MapEdit | Literal["stale", "fetch"]:
        """Apply ``change`` if it is the next version: the edit; ``"stale"`` for an old or
        repeated one; ``"fetch"`` when the agent must ask for the whole map (a version was
        missed, or the map was replaced)."""
        if change.version <= self.version:
            self.ignored += 1
            return "stale"
        if change.full or change.version != self.version + 1:
            return "fetch"
        try:
            self.grid = apply_edit(self.grid, change.edit)
        except ValueError:
            return "fetch"  # not our map (cannot happen with one world): take the world's
        self.version = change.version
        return change.edit

    def replace(self, grid: OccupancyGrid, version: int) -> bool:
        """Take the whole map at ``version``; ``False`` if it is older than ours."""
        if version < self.version:
            return False
        self.grid, self.version = grid, version
        return True

    def decide(
        self, edit: MapEdit, waypoints: NDArray[np.float64], position: NDArray[np.float64]
    ) -> Decision:
        """What ``edit`` means for the path ``waypoints`` of an agent at ``position``."""
        rest = remaining_path(waypoints, position)
        if edit.add and corridor_touched(rest, edit.add, self.radius + CORRIDOR_MARGIN):
            return "replan"
        if edit.remove:
            return "shortcut"
        return "keep"


class PathKeeper:
    """The agent's path and controller through map changes.

    Args:
        follower: the agent's map at the version it planned on.
        make: a new controller for ``(path, grid)``.
        publish: sends a :class:`~swarm.wire.messages.Plan` for ``(path, seconds, replan)``.
        fetch: starts a query for the whole map; returns a poller whose ``poll()`` gives
            ``None`` while waiting, then the list of reply payloads.
        radius, goal: the agent's.
        shortcuts: also plan when obstacles are removed, and switch to a clearly shorter path.
    """

    def __init__(
        self,
        follower: MapFollower,
        make: Callable[[Any, OccupancyGrid], Any],
        publish: Callable[[Any, float, bool], None],
        fetch: Callable[[], Any],
        goal: tuple[float, float],
        *,
        shortcuts: bool = True,
        name: str = "",
    ) -> None:
        self.follower = follower
        self.make = make
        self.publish = publish
        self.fetch = fetch
        self.goal = goal
        self.shortcuts = shortcuts
        self.name = name  # the agent's id, for the log
        self.path: Any = None
        self.controller: Any = None
        self.waiting = ""  # why the agent has no path now ("" = it has one)
        self.replans = 0
        self.parked = ParkedWatch(follower.radius, CORRIDOR_MARGIN)
        self._next_look = -math.inf  # [s] when watch() looks at the progress next
        self._query: Any = None

    def first(self, start: tuple[float, float]) -> str:
        """Plan from ``start``; the error ("" = planned, controller made)."""
        got = plan_timed(self.follower.grid, self.follower.radius, start, self.goal)
        if got.path is None:
            return got.error
        self._adopt(got, replan=False)
        return ""

    def follow(self, changes: list[MapChange], position: tuple[float, float]) -> None:
        """Take ``changes`` (oldest first) for an agent now at ``position``."""
        from swarm.wire import messages as m

        if self._query is not None:
            replies = self._query.poll()
            if replies is not None:
                self._query = None
                for raw in replies:
                    try:
                        msg = m.decode(raw)
                    except m.MessageError:
                        continue
                    if isinstance(msg, m.MapData) and self.follower.replace(
                        msg.to_grid(), msg.version
                    ):
                        self._replan(position, "the map was replaced")
        for change in changes:
            got = self.follower.take(change)
            if got == "stale":
                continue
            if got == "fetch":
                if self._query is None:
                    self._query = self.fetch()
                continue
            self._on_edit(got, position)

    def _on_edit(self, edit: MapEdit, position: tuple[float, float]) -> None:
        if self.path is None:
            self._replan(position, "a map change may open a way")
            return
        decision = self.follower.decide(edit, self.path.waypoints, np.asarray(position))
        if decision == "replan":
            self._replan(position, "a new obstacle cuts the path")
            return
        if decision == "shortcut" and self.shortcuts:
            from swarm.planning.replan import polyline_length, worth_switching

            got = self._plan(position)
            rest = polyline_length(remaining_path(self.path.waypoints, position))
            if got.path is not None and worth_switching(rest, float(got.path.length)):  # type: ignore[attr-defined]
                self._adopt(got, replan=True)
                log.info("agent %s: map version %d: a shorter way opened; replanned %.2f m "
                         "(%.2f m left before)", self.name, self.follower.version,
                         got.path.length, rest)  # type: ignore[attr-defined]  # fmt: skip
                return
        # The path stands; the controller learns the new walls (its obstacle field).
        self.controller = self.make(self.path, self.follower.grid)

    def _replan(self, position: tuple[float, float], why: str) -> None:
        got = self._plan(position)
        if got.path is None:
            self.path = None
            self.waiting = f"no path after a map change ({why}): {got.error}; waiting for the next"
            log.warning("agent %s: %s", self.name, self.waiting)
            return
        self._adopt(got, replan=True)
        log.info("agent %s: map version %d: %s; replanned %.2f m in %.0f ms", self.name,
                 self.follower.version, why, got.path.length, 1e3 * got.seconds)  # type: ignore[attr-defined]  # fmt: skip

    def watch(self, t: float, position: tuple[float, float], peers: Any) -> bool:
        """Plan around parked robots (``peers``: ids, positions, velocities, radii, flags, as
        the agent holds them) when the agent at ``position`` is stuck at ``t`` [s] behind them,
        and again without a robot that moved; whether the path (and controller) changed."""
        if self.path is None:
            return False
        gone = self.parked.moved(peers)
        if gone:
            got = self._plan(position)
            if got.path is None:
                return False  # the path around them still leads to the goal
            self._adopt(got, replan=True)
            log.info("agent %s: parked %s moved; replanned %.2f m", self.name, ", ".join(gone),
                     got.path.length)  # type: ignore[attr-defined]  # fmt: skip
            return True
        if t < self._next_look:
            return False  # progress is a matter of seconds: looked at 4 times a second
        self._next_look = t + LOOK_PERIOD
        rest = remaining_path(self.path.waypoints, np.asarray(position))
        found = self.parked.blocking(t, position, rest, peers)
        if not found:
            return False
        discs = tuple(self.parked.discs.values()) + tuple(found.values())
        got = plan_timed(self.follower.grid, self.follower.radius, position, self.goal, discs)
        names = ", ".join(found)
        if got.path is None:
            log.info("agent %s: stuck behind parked %s, no way around (%s); keeps its path",
                     self.name, names, got.error)  # fmt: skip
            return False
        self.parked.discs.update(found)
        self._adopt(got, replan=True)
        log.info("agent %s: stuck behind parked %s; replanned around %.2f m in %.0f ms",
                 self.name, names, got.path.length, 1e3 * got.seconds)  # type: ignore[attr-defined]  # fmt: skip
        return True

    def _plan(self, position: tuple[float, float]) -> Planned:
        discs = tuple(self.parked.discs.values())
        return plan_timed(self.follower.grid, self.follower.radius, position, self.goal, discs)

    def _adopt(self, got: Planned, *, replan: bool) -> None:
        self.parked.restart()
        self.path = got.path
        self.waiting = ""
        self.controller = self.make(got.path, self.follower.grid)
        self.replans += int(replan)
        self.publish(got.path, got.seconds, replan)
