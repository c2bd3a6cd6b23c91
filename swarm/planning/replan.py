"""When a map change matters to a path (the paper's rule: Theta* reruns only on a significant
change of the static map).

An agent needs the *corridor* of what is left of its path: the polyline from where it is to
its goal, widened by its radius plus a margin. A rectangle that becomes an obstacle matters
when it comes closer to that polyline than the half-width (:func:`corridor_touched`); anything
else, however large, does not cost a replan. A rectangle that becomes free may shorten the
route: :func:`worth_switching` compares a new plan with what is left of the old one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "corridor_touched",
    "polyline_length",
    "remaining_path",
    "segment_rect_distance",
    "worth_switching",
]


def remaining_path(waypoints: ArrayLike, position: ArrayLike) -> NDArray[np.float64]:
    """What is left of the path ``waypoints`` (K, 2) [m] for an agent at ``position``: the
    position, then the waypoints after the segment nearest to it (the last one is the goal)."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(position, dtype=np.float64).reshape(2)
    if len(w) < 2:
        return np.vstack([p, w]) if len(w) else p[None, :]
    a, b = w[:-1], w[1:]
    ab = b - a
    den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / den, 0.0, 1.0)
    d = np.hypot(*(a + t[:, None] * ab - p).T)
    k = int(np.argmin(d))
    out: NDArray[np.float64] = np.vstack([p, w[k + 1 :]])
    return out


def polyline_length(points: ArrayLike) -> float:
    """Length [m] of a polyline (K, 2)."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(q, axis=0).T))) if len(q) > 1 else 0.0


def _point_rect(p: NDArray[np.float64], r: Sequence[float]) -> float:
    dx = max(r[0] - p[0], 0.0, p[0] - r[2])
    dy = max(r[1] - p[1], 0.0, p[1] - r[3])
    return math.hypot(dx, dy)


def _point_segment(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den <= 0 else min(1.0, max(0.0, float((p - a) @ ab) / den))
    q = a + t * ab
    return math.hypot(p[0] - q[0], p[1] - q[1])


def _segment_crosses_rect(
    a: NDArray[np.float64], b: NDArray[np.float64], r: Sequence[float]
) -> bool:
    """Liang-Barsky clipping: whether segment ``ab`` meets the closed rectangle ``r``."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for p, q in (
        (-d[0], a[0] - r[0]),
        (d[0], r[2] - a[0]),
        (-d[1], a[1] - r[1]),
        (d[1], r[3] - a[1]),
    ):
        if p == 0.0:
            if q < 0.0:
                return False
            continue
        t = q / p
        if p < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return False
    return True


def segment_rect_distance(a: ArrayLike, b: ArrayLike, rect: Sequence[float]) -> float:
    """Euclidean distance [m] between segment ``ab`` and the closed rectangle ``rect``
    ``(x0, y0, x1, y1)``; 0 when they meet."""
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    if _segment_crosses_rect(pa, pb, rect):
        return 0.0
    corners = (
        np.array([rect[0], rect[1]]),
        np.array([rect[2], rect[1]]),
        np.array([rect[0], rect[3]]),
        np.array([rect[2], rect[3]]),
    )
    return min(
        _point_rect(pa, rect),
        _point_rect(pb, rect),
        *(_point_segment(c, pa, pb) for c in corners),
    )


def corridor_touched(path: ArrayLike, rects: Sequence[Sequence[float]], half_width: float) -> bool:
    """Whether any of ``rects`` comes closer than ``half_width`` [m] to the polyline ``path``
    (K, 2): the rectangle cuts the corridor the path needs."""
    q = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if not len(rects) or not len(q):
        return False
    if len(q) == 1:
        return any(_point_rect(q[0], r) < half_width for r in rects)
    for r in rects:
        # cheap reject: the rectangle grown by the half-width misses the path's bounding box
        if (
            r[0] - half_width > q[:, 0].max()
            or r[2] + half_width < q[:, 0].min()
            or r[1] - half_width > q[:, 1].max()
            or r[3] + half_width < q[:, 1].min()
        ):
            continue
        for k in range(len(q) - 1):
            if segment_rect_distance(q[k], q[k + 1], r) < half_width:
                return True
    return False


def worth_switching(
    remaining_length: float, new_length: float, *, ratio: float = 0.9, at_least: float = 1.0
) -> bool:
    """Whether a new plan of ``new_length`` [m] is worth leaving a path with
    ``remaining_length`` [m] left: shorter by ``at_least`` metres and by the factor ``ratio``."""
    return new_length <= ratio * remaining_length and remaining_length - new_length >= at_least
