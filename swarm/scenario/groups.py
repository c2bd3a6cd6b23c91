"""The ``[[groups]]`` generators: ``circle``, ``line`` and ``swap`` (``docs/contract.md``,
"Scenario file")."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from swarm.scenario.reader import AgentDraft, TableReader, body

__all__ = ["GROUP_KEYS", "GROUP_KINDS", "circle_positions", "parse_group", "swap_positions"]

GROUP_KINDS = ("circle", "line", "swap")
_GROUP_COMMON = ("kind", "count", "agent_radius", "max_speed", "spawn_at")
GROUP_KEYS: dict[str, tuple[str, ...]] = {
    "circle": (*_GROUP_COMMON, "center", "radius", "phase"),
    "line": (*_GROUP_COMMON, "starts", "goals"),
    "swap": (*_GROUP_COMMON, "ends", "spacing"),
}


def parse_group(r: TableReader, tbl: Mapping[str, Any], prefix: str) -> list[AgentDraft]:
    if "kind" not in tbl:
        raise r.error(
            f"{prefix}.kind", "is required", f"add kind = one of {', '.join(GROUP_KINDS)}"
        )
    kind = r.string(tbl, "kind", f"{prefix}.kind", default="")
    if kind not in GROUP_KINDS:
        close = difflib.get_close_matches(kind, GROUP_KINDS, n=1, cutoff=0.4)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise r.error(
            f"{prefix}.kind",
            f"unknown group kind {kind!r}",
            f"{hint}use one of {', '.join(GROUP_KINDS)}",
        )
    r.keys(tbl, prefix, GROUP_KEYS[kind])
    count = r.integer(tbl, "count", f"{prefix}.count", lo=1)
    radius, speed, spawn = body(r, tbl, prefix, "agent_radius")
    if kind == "circle":
        starts, goals = _circle(r, tbl, prefix, count, radius)
    elif kind == "line":
        starts, goals = _line(r, tbl, prefix, count)
    else:
        starts, goals = _swap(r, tbl, prefix, count, radius)
    n = len(starts)
    return [
        AgentDraft(
            None,
            (float(starts[k, 0]), float(starts[k, 1])),
            (float(goals[k, 0]), float(goals[k, 1])),
            radius,
            speed,
            spawn,
            None,
            f"{prefix} (agent {k + 1} of {n})",
            explicit=False,
        )
        for k in range(n)
    ]


def circle_positions(
    count: int, center: tuple[float, float], radius: float, phase: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals ``(count, 2)`` [m, world frame] of the antipodal circle: agent ``k`` at
    angle ``phase + 2*pi*k/count`` [rad] on the circle, its goal the opposite point."""
    ang = phase + 2.0 * np.pi * np.arange(count) / count
    offs = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    c = np.asarray(center, dtype=np.float64)
    return c + offs, c - offs


def _circle(
    r: TableReader, tbl: Mapping[str, Any], prefix: str, count: int, agent_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    center = r.point(tbl, "center", f"{prefix}.center")
    radius = r.number(
        tbl,
        "radius",
        f"{prefix}.radius",
        lo=0.0,
        lo_open=True,
        what="the circle radius in metres > 0",
    )
    phase = r.number(tbl, "phase", f"{prefix}.phase", default=0.0, what="an angle in radians")
    if count > 1:
        chord = 2.0 * radius * math.sin(math.pi / count)
        if chord < 2.0 * agent_radius:
            need = agent_radius / math.sin(math.pi / count)
            raise r.error(
                f"{prefix}.radius",
                f"{count} agents of radius {agent_radius:g} m overlap on a circle of radius "
                f"{radius:g} m (neighbours {chord:.3g} m apart)",
                f"use radius >= {need:.3g} or fewer agents",
            )
    return circle_positions(count, center, radius, phase)


def _spread(a: tuple[float, float], b: tuple[float, float], count: int) -> np.ndarray:
    s = np.array([0.5]) if count == 1 else np.linspace(0.0, 1.0, count)
    pa, pb = np.asarray(a), np.asarray(b)
    return np.asarray(pa + s[:, None] * (pb - pa), dtype=np.float64)


def _line(
    r: TableReader, tbl: Mapping[str, Any], prefix: str, count: int
) -> tuple[np.ndarray, np.ndarray]:
    sa, sb = r.segment(tbl, "starts", f"{prefix}.starts")
    ga, gb = r.segment(tbl, "goals", f"{prefix}.goals")
    return _spread(sa, sb, count), _spread(ga, gb, count)


def swap_positions(
    a: tuple[float, float], b: tuple[float, float], count: int, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals ``(2*count, 2)`` [m, world frame] of a corridor swap between ends ``a``
    and ``b``: the queue behind ``a`` first (front agent first), then the queue behind ``b``.
    The front agent of each queue goes to the deepest slot at the other end."""
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    u = (pb - pa) / np.linalg.norm(pb - pa)
    k = np.arange(count, dtype=np.float64)[:, None] * spacing
    slots_a = pa - k * u  # k = 0 is the front of the queue at a
    slots_b = pb + k * u
    starts = np.concatenate([slots_a, slots_b])
    goals = np.concatenate([slots_b[::-1], slots_a[::-1]])
    return starts, goals


def _swap(
    r: TableReader, tbl: Mapping[str, Any], prefix: str, count: int, agent_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    a, b = r.segment(tbl, "ends", f"{prefix}.ends")
    if a == b:
        raise r.error(f"{prefix}.ends", "the two ends are the same point", "move one end")
    spacing = r.number(
        tbl,
        "spacing",
        f"{prefix}.spacing",
        default=2.0 * agent_radius + 0.2,
        lo=2.0 * agent_radius,
        what=f"metres >= 2*agent_radius = {2 * agent_radius:g}",
    )
    return swap_positions(a, b, count, spacing)
