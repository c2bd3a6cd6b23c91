"""Contact bookkeeping: episodes counted from pymunk's ``begin``/``separate`` callbacks.

An agent-agent episode is one touching interval of one pair of agents; an agent-obstacle episode
is one interval in which an agent touches any obstacle shape, so sliding along a wall that the
decomposition split into several boxes is still one episode. Each episode records where it
began, for the report and the plots.
"""

from __future__ import annotations

import pymunk

__all__ = ["ContactLog", "contact_point"]


def contact_point(arbiter: pymunk.Arbiter) -> tuple[float, float]:
    """Where two shapes touch [m, world frame]: the first point of the contact manifold, or the
    midpoint of the two shapes' bounding boxes when there is no manifold yet."""
    points = arbiter.contact_point_set.points
    if points:
        p = points[0].point_a
        return float(p.x), float(p.y)
    a, b = arbiter.shapes
    ba, bb = a.bb, b.bb
    x = 0.25 * float(ba.left + ba.right + bb.left + bb.right)
    y = 0.25 * float(ba.bottom + ba.top + bb.bottom + bb.top)
    return x, y


class ContactLog:
    """Episode counts (totals and per agent) and where each episode began."""

    def __init__(self) -> None:
        self.agent_agent = 0
        self.agent_obstacle = 0
        self.agent_mover = 0  # an agent touched a non-cooperative mover (world.movers)
        self.movers: set[str] = set()
        self.points: list[tuple[str, float, float, float]] = []  # (kind, t [s], x, y [m])
        self.per_agent: dict[str, int] = {}  # episodes per agent, removed agents kept
        self._touching_walls: dict[str, int] = {}  # obstacle shapes an agent touches now

    def add_agent(self, agent_id: str) -> None:
        """Start counting for ``agent_id`` (an earlier count of the same id is kept)."""
        self.per_agent.setdefault(agent_id, 0)
        self._touching_walls[agent_id] = 0

    def remove_agent(self, agent_id: str) -> None:
        """``agent_id``'s body left the world (its count stays readable)."""
        self._touching_walls.pop(agent_id, None)

    def agents_touched(self, a: str, b: str, arbiter: pymunk.Arbiter, t: float) -> None:
        """Bodies ``a`` and ``b`` began touching at simulated time ``t`` [s] (two agents, or an
        agent and a mover; two movers touching is not an agents' contact and is not counted)."""
        kind = "agent_mover" if a in self.movers or b in self.movers else "agent_agent"
        if a in self.movers and b in self.movers:
            return
        if kind == "agent_mover":
            self.agent_mover += 1
        else:
            self.agent_agent += 1
        self.per_agent[a] += 1
        self.per_agent[b] += 1
        self.points.append((kind, t, *contact_point(arbiter)))

    def wall_touched(self, agent: str, arbiter: pymunk.Arbiter, t: float) -> None:
        """``agent`` began touching one obstacle shape; a new episode if it touched none (a
        mover's walls are its script's business, not counted)."""
        if self._touching_walls[agent] == 0 and agent not in self.movers:
            self.agent_obstacle += 1
            self.per_agent[agent] += 1
            self.points.append(("agent_obstacle", t, *contact_point(arbiter)))
        self._touching_walls[agent] += 1

    def wall_left(self, agent: str) -> None:
        """``agent`` stopped touching one obstacle shape."""
        if agent in self._touching_walls:
            self._touching_walls[agent] = max(0, self._touching_walls[agent] - 1)
