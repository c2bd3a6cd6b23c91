"""Theta*: any-angle shortest paths on an occupancy grid.

Basic Theta* (Daniel, Nash, Koenig, Felner, "Theta*: Any-Angle Path Planning on Grids", JAIR 39,
2010) on the lattice of cell *corners*, with a continuous start and goal.

Search graph
    The vertices are the corners ``(i, j)``, ``0 <= i <= W``, ``0 <= j <= H`` (corner ``(i, j)`` is
    the world point ``origin + (i, j) * resolution``), plus the start and the goal as two extra
    vertices. A corner is usable when at least one of its four cells is free. Each corner has up to
    eight unit moves (the same line-of-sight rules below, applied to a unit step). The start is
    joined to the corners of the free cell(s) it lies in, the goal likewise. When a vertex ``s``
    with parent ``p`` is expanded, a neighbour ``n`` gets parent ``p`` if ``p`` sees ``n`` (path 2
    of the paper), otherwise parent ``s`` (path 1). The heuristic is the Euclidean distance to the
    goal. A straight start-goal line of sight is tried first.

Line of sight (the rules of the GPPC any-angle track and of ``docs/contract.md``)
    1. a segment never enters the interior of a blocked cell;
    2. it never runs along an edge shared by two blocked cells (outside the map counts as
       blocked, so never along the border next to a blocked cell);
    3. it never passes *through* a double corner: a lattice point where exactly two diagonally
       touching cells are blocked. A straight segment whose relative interior contains such a
       point always goes from one free quadrant to the other, so that is the test. A path may
       still end or start there, and a double corner is never a turning point of a path (a turn
       there would also pass from one free quadrant to the other; Theta* never needs one).
    A path may touch corners of blocked cells and run along their edges otherwise.
    4. A start or goal lying exactly on a double corner may only leave/enter through the closed
       quadrant of its *lower-right* cell (x+, y-) in our y-up world frame: the GPPC "south-east"
       rule, written in their y-down frame, where a corner is the top-left corner of its own cell.
       If that cell is blocked (the other diagonal orientation), the upper-right cell (x+, y+) is
       used instead.

Numbers: all geometry runs in lattice units (a corner is an integer point); the line-of-sight
kernel compares crossing parameters by cross-multiplication, without division, so it is exact
for integer and half-integer end points (cell corners and cell centres). The search is a numba
kernel with a binary heap over flat arrays; its compiled code is cached on disk
(``cache=True``), so a fresh process pays only the cache load on its first plan.

This module is pure: numpy and numba only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = ["NoPathError", "PlannedPath", "ThetaStar", "plan"]

# Unit moves in the order of the bits of the neighbour mask.
_DX = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
_DY = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)

_KIND_UNUSABLE = 0
_KIND_CORNER = 1
_KIND_DOUBLE = 2


class NoPathError(Exception):
    """The goal cannot be reached from the start (on the inflated grid)."""


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """A planned path.

    Attributes:
        waypoints: ``(K, 2)`` float64 array of positions [m, world frame], ``K >= 2``; the first row
            is the start, the last row the goal. For ``start == goal`` it is ``[start, goal]``.
        length: sum of the segment lengths [m].
    """

    waypoints: NDArray[np.float64]
    length: float


# --------------------------------------------------------------------------- numba kernels
@njit(cache=True, inline="always")
def _blocked(blk: NDArray[np.uint8], ix: int, iy: int) -> bool:
    """Cell ``(ix, iy)`` blocked; ``blk`` is padded by one blocked cell on every side."""
    return bool(blk[iy + 1, ix + 1] != 0)


@njit(cache=True)
def _los(
    blk: NDArray[np.uint8],
    kind: NDArray[np.uint8],
    w1: int,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
) -> bool:
    """Line of sight between two points in lattice units (rules 1-3 of the module docstring)."""
    dx = x1 - x0
    dy = y1 - y0
    if dx == 0.0 and dy == 0.0:
        return True
    if dx == 0.0 or dy == 0.0:
        vertical = dx == 0.0
        c = x0 if vertical else y0  # the constant coordinate
        a0 = y0 if vertical else x0
        a1 = y1 if vertical else x1
        lo = min(a0, a1)
        hi = max(a0, a1)
        k0 = math.floor(lo)
        k1 = math.ceil(hi) - 1
        if c == math.floor(c):  # on a lattice line: one of the two side cells must be free
            ci = int(c)
            for k in range(k0, k1 + 1):
                if vertical:
                    if _blocked(blk, ci - 1, k) and _blocked(blk, ci, k):
                        return False
                elif _blocked(blk, k, ci - 1) and _blocked(blk, k, ci):
                    return False
            for k in range(math.floor(lo) + 1, math.ceil(hi)):
                node = k * w1 + ci if vertical else ci * w1 + k
                if kind[node] == _KIND_DOUBLE:
                    return False
            return True
        ci = math.floor(c)
        for k in range(k0, k1 + 1):
            if vertical:
                if _blocked(blk, ci, k):
                    return False
            elif _blocked(blk, k, ci):
                return False
        return True
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    ix = math.floor(x0) if sx > 0 else math.ceil(x0) - 1
    iy = math.floor(y0) if sy > 0 else math.ceil(y0) - 1
    jx = math.ceil(x1) - 1 if sx > 0 else math.floor(x1)
    jy = math.ceil(y1) - 1 if sy > 0 else math.floor(y1)
    bx = float(ix + 1 if sx > 0 else ix)  # next vertical lattice line crossed
    by = float(iy + 1 if sy > 0 else iy)
    adx = abs(dx)
    ady = abs(dy)
    for _ in range(abs(jx - ix) + abs(jy - iy) + 1):
        if _blocked(blk, ix, iy):
            return False
        if ix == jx and iy == jy:
            return True
        tx = abs(bx - x0) * ady  # crossing parameters, both scaled by |dx| |dy|
        ty = abs(by - y0) * adx
        if tx < ty:
            ix += sx
            bx += sx
        elif ty < tx:
            iy += sy
            by += sy
        else:  # through the lattice point (bx, by): the two side cells must not both be blocked
            if _blocked(blk, ix + sx, iy) and _blocked(blk, ix, iy + sy):
                return False
            ix += sx
            iy += sy
            bx += sx
            by += sy
        if (ix - jx) * sx > 0 or (iy - jy) * sy > 0:  # only reachable through rounding
            return True
    return True


@njit(cache=True, inline="always")
def _node_xy(n: int, w1: int, nlat: int, pts: NDArray[np.float64]) -> tuple[float, float]:
    if n < nlat:
        return float(n % w1), float(n // w1)
    return pts[n - nlat, 0], pts[n - nlat, 1]


@njit(cache=True, inline="always")
def _quadrant_ok(qx: int, qy: int, dx: float, dy: float) -> bool:
    """Direction ``(dx, dy)`` lies in the closed quadrant ``(qx, qy)`` (0 = no restriction)."""
    return dx * qx >= 0.0 and dy * qy >= 0.0


@njit(cache=True)
def _sees(
    blk: NDArray[np.uint8],
    kind: NDArray[np.uint8],
    w1: int,
    nlat: int,
    pts: NDArray[np.float64],
    quad: NDArray[np.int64],
    a: int,
    b: int,
) -> bool:
    """Line of sight between vertices ``a`` and ``b``, with rule 4 for a start/goal vertex."""
    ax, ay = _node_xy(a, w1, nlat, pts)
    bx, by = _node_xy(b, w1, nlat, pts)
    if a >= nlat and not _quadrant_ok(quad[a - nlat, 0], quad[a - nlat, 1], bx - ax, by - ay):
        return False
    if b >= nlat and not _quadrant_ok(quad[b - nlat, 0], quad[b - nlat, 1], ax - bx, ay - by):
        return False
    return _los(blk, kind, w1, ax, ay, bx, by)


@njit(cache=True, inline="always")
def _heap_less(hkey: NDArray[np.float64], hg: NDArray[np.float64], a: int, b: int) -> bool:
    # Ties on f go to the larger g (deeper vertex): far fewer expansions in open space.
    return bool(hkey[a] < hkey[b] or (hkey[a] == hkey[b] and hg[a] > hg[b]))


@njit(cache=True)
def _heap_up(
    heap: NDArray[np.int64],
    hpos: NDArray[np.int64],
    hkey: NDArray[np.float64],
    hg: NDArray[np.float64],
    i: int,
) -> None:
    n = heap[i]
    while i > 0:
        parent = (i - 1) >> 1
        m = heap[parent]
        if not _heap_less(hkey, hg, n, m):
            break
        heap[i] = m
        hpos[m] = i
        i = parent
    heap[i] = n
    hpos[n] = i


@njit(cache=True, inline="always")
def _relax(
    n: int,
    cand: float,
    par: int,
    h: float,
    gen: int,
    stamp: NDArray[np.int64],
    g: NDArray[np.float64],
    parent: NDArray[np.int64],
    hkey: NDArray[np.float64],
    heap: NDArray[np.int64],
    hpos: NDArray[np.int64],
    size: int,
) -> int:
    """Give vertex ``n`` cost ``cand`` via ``par`` (heuristic ``h``): push it if it is new in
    this search, else move it up the heap. Returns the new heap size."""
    fresh = stamp[n] != gen
    stamp[n] = gen
    g[n] = cand
    parent[n] = par
    hkey[n] = cand + h
    if fresh:
        heap[size] = n
        size += 1
        _heap_up(heap, hpos, hkey, g, size - 1)
    else:
        _heap_up(heap, hpos, hkey, g, hpos[n])
    return size


@njit(cache=True)
def _heap_pop(
    heap: NDArray[np.int64],
    hpos: NDArray[np.int64],
    hkey: NDArray[np.float64],
    hg: NDArray[np.float64],
    size: int,
) -> int:
    top = int(heap[0])
    size -= 1
    if size > 0:
        n = heap[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and _heap_less(hkey, hg, heap[c + 1], heap[c]):
                c += 1
            if not _heap_less(hkey, hg, heap[c], n):
                break
            heap[i] = heap[c]
            hpos[heap[c]] = i
            i = c
        heap[i] = n
        hpos[n] = i
    hpos[top] = -1
    return top


@njit(cache=True)
def _search(
    blk: NDArray[np.uint8],
    kind: NDArray[np.uint8],
    nbmask: NDArray[np.uint8],
    w1: int,
    pts: NDArray[np.float64],
    quad: NDArray[np.int64],
    start_links: NDArray[np.int64],
    goal_links: NDArray[np.int64],
    g: NDArray[np.float64],
    parent: NDArray[np.int64],
    stamp: NDArray[np.int64],
    heap: NDArray[np.int64],
    hpos: NDArray[np.int64],
    hkey: NDArray[np.float64],
    gen: int,
    out: NDArray[np.int64],
) -> int:
    """One Theta* query. Returns the number of vertices written to ``out`` (goal first), 0 if the
    goal is unreachable. ``stamp[n] == gen`` marks vertices touched by this query,
    ``stamp[n] == -gen`` closed ones, ``stamp[nlat + 2 + n] == gen`` corners linked to the goal."""
    nlat = kind.shape[0]
    s_id = nlat
    g_id = nlat + 1
    gx = pts[1, 0]
    gy = pts[1, 1]
    dxs = (1, 1, 0, -1, -1, -1, 0, 1)
    dys = (0, 1, 1, 1, 0, -1, -1, -1)
    for k in range(goal_links.shape[0]):
        stamp[nlat + 2 + goal_links[k]] = gen

    if _sees(blk, kind, w1, nlat, pts, quad, s_id, g_id):
        out[0] = g_id
        out[1] = s_id
        return 2

    size = 0
    stamp[s_id] = gen
    g[s_id] = 0.0
    parent[s_id] = s_id
    hkey[s_id] = math.hypot(pts[0, 0] - gx, pts[0, 1] - gy)
    heap[0] = s_id
    hpos[s_id] = 0
    size = 1
    found = False
    while size > 0:
        s = _heap_pop(heap, hpos, hkey, g, size)
        size -= 1
        if s == g_id:
            found = True
            break
        stamp[s] = -gen
        if s == s_id:
            for k in range(start_links.shape[0]):
                n = start_links[k]
                if stamp[n] == -gen:
                    continue
                nx, ny = float(n % w1), float(n // w1)
                cand = math.hypot(nx - pts[0, 0], ny - pts[0, 1])
                if stamp[n] != gen or cand < g[n]:
                    h = math.hypot(nx - gx, ny - gy)
                    size = _relax(n, cand, s_id, h, gen, stamp, g, parent, hkey, heap, hpos, size)
            continue
        p = parent[s]
        px, py = _node_xy(p, w1, nlat, pts)
        sxf = float(s % w1)
        syf = float(s // w1)
        s_turns = kind[s] != _KIND_DOUBLE  # a double corner is never a turning point
        mask = nbmask[s]
        n_goal = 1 if stamp[nlat + 2 + s] == gen else 0
        for k in range(8 + n_goal):
            if k < 8:
                if not (mask >> k) & 1:
                    continue
                n = s + dxs[k] + dys[k] * w1
                nx = sxf + dxs[k]
                ny = syf + dys[k]
            else:
                n = g_id
                nx = gx
                ny = gy
            if stamp[n] == -gen:
                continue
            fresh = stamp[n] != gen
            via_p = g[p] + math.hypot(nx - px, ny - py)
            if not fresh and g[n] <= via_p:
                continue  # path 2 is never worse than path 1, so nothing can improve n
            if _sees(blk, kind, w1, nlat, pts, quad, p, n):
                cand = via_p
                par = p
            elif s_turns:
                cand = g[s] + math.hypot(nx - sxf, ny - syf)
                par = s
            else:
                continue
            if fresh or cand < g[n]:
                h = math.hypot(nx - gx, ny - gy)
                size = _relax(n, cand, par, h, gen, stamp, g, parent, hkey, heap, hpos, size)
    if not found:
        return 0
    count = 0
    n = g_id
    while True:
        out[count] = n
        count += 1
        if n == s_id:
            break
        n = parent[n]
    return count


# --------------------------------------------------------------------------- Python side
def _lattice_tables(
    occupied: NDArray[np.bool_],
) -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.uint8]]:
    """Padded blocked cells, the kind of every corner and its unit-move bit mask.

    Returns ``blk`` ``(H+2, W+2)`` (1 = blocked, border blocked), ``kind`` (flat, ``(H+1)*(W+1)``:
    0 unusable, 1 corner, 2 double corner) and ``nbmask`` (flat, bit ``k`` = unit move
    ``(_DX[k], _DY[k])`` allowed).
    """
    h, w = occupied.shape
    blk = np.ones((h + 2, w + 2), dtype=np.uint8)
    blk[1:-1, 1:-1] = occupied
    free = blk == 0
    ne = free[1:, 1:]  # cell (i, j) of corner (i, j)
    nw = free[1:, :-1]  # cell (i-1, j)
    se = free[:-1, 1:]  # cell (i, j-1)
    sw = free[:-1, :-1]  # cell (i-1, j-1)
    usable = ne | nw | se | sw
    double = (ne & sw & ~nw & ~se) | (nw & se & ~ne & ~sw)
    kind = np.where(double, _KIND_DOUBLE, np.where(usable, _KIND_CORNER, _KIND_UNUSABLE))
    moves = [
        se | ne,  # (+1, 0): along y = j, cells (i, j-1) and (i, j)
        ne,  # (+1, +1)
        nw | ne,  # (0, +1)
        nw,  # (-1, +1)
        sw | nw,  # (-1, 0)
        sw,  # (-1, -1)
        sw | se,  # (0, -1)
        se,  # (+1, -1)
    ]
    mask = np.zeros((h + 1, w + 1), dtype=np.uint8)
    for bit, ok in enumerate(moves):
        mask |= ok.astype(np.uint8) << np.uint8(bit)
    return blk, kind.astype(np.uint8).ravel(), mask.ravel()


class ThetaStar:
    """Theta* planner for one map and one robot radius.

    The grid is inflated once by ``radius`` [m] (:meth:`OccupancyGrid.inflate`) and the lattice
    tables and search buffers are kept, so repeated :meth:`plan` calls cost only the search.
    Not thread-safe (the buffers are shared between queries).
    """

    def __init__(self, grid: OccupancyGrid, radius: float = 0.0) -> None:
        if not (math.isfinite(radius) and radius >= 0):
            raise ValueError(f"radius must be a finite number >= 0 [m], got {radius!r}")
        self.grid = grid
        self.radius = float(radius)
        self.inflated = grid.inflate(radius)
        self._blk, self._kind, self._nbmask = _lattice_tables(self.inflated.occupied)
        self._w1 = grid.width + 1
        nlat = self._kind.shape[0]
        n = nlat + 2
        self._g = np.zeros(n, dtype=np.float64)
        self._parent = np.zeros(n, dtype=np.int64)
        self._stamp = np.zeros(n + nlat, dtype=np.int64)
        self._heap = np.zeros(n, dtype=np.int64)
        self._hpos = np.full(n, -1, dtype=np.int64)
        self._hkey = np.zeros(n, dtype=np.float64)
        self._out = np.zeros(n, dtype=np.int64)
        self._gen = 0

    # ------------------------------------------------------------------ helpers
    def _check_point(self, name: str, xy: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name} must be a finite (x, y) position [m], got {xy!r}")
        grid = self.inflated
        if not bool(grid.contains(p)):
            xmin, xmax, ymin, ymax = grid.extent
            raise ValueError(
                f"{name} ({p[0]:g}, {p[1]:g}) is outside the map "
                f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m ({self.grid.source})"
            )
        if not bool(grid.is_free(p)):
            why = "inside an obstacle"
            if self.radius > 0 and bool(self.grid.is_free(p)):
                why = f"closer than the robot radius {self.radius:g} m to an obstacle"
            raise ValueError(f"{name} ({p[0]:g}, {p[1]:g}) is {why} ({self.grid.source})")
        return p

    def _cells_of(self, q: NDArray[np.float64]) -> tuple[list[tuple[int, int]], tuple[int, int]]:
        """Free cells whose closed square holds lattice point ``q``, and the rule-4 quadrant."""
        xs = [int(q[0]) - 1, int(q[0])] if q[0] == math.floor(q[0]) else [math.floor(q[0])]
        ys = [int(q[1]) - 1, int(q[1])] if q[1] == math.floor(q[1]) else [math.floor(q[1])]
        occ = self.inflated.occupied
        h, w = occ.shape
        cells = [
            (ix, iy) for ix in xs for iy in ys if 0 <= ix < w and 0 <= iy < h and not occ[iy, ix]
        ]
        quad = (0, 0)
        if len(xs) == 2 and len(ys) == 2:
            i, j = int(q[0]), int(q[1])
            if self._kind[j * self._w1 + i] == _KIND_DOUBLE:
                own = (i, j - 1) if (i, j - 1) in cells else (i, j)  # lower-right, else upper-right
                cells = [own]
                quad = (1, -1) if own[1] == j - 1 else (1, 1)
        return cells, quad

    def _links(self, cells: list[tuple[int, int]]) -> NDArray[np.int64]:
        ids = {(iy + b) * self._w1 + ix + a for ix, iy in cells for a in (0, 1) for b in (0, 1)}
        return np.array(sorted(ids), dtype=np.int64)

    # ------------------------------------------------------------------ public
    def plan(self, start: ArrayLike, goal: ArrayLike) -> PlannedPath:
        """Shortest any-angle path from ``start`` to ``goal`` [m, world frame].

        Raises:
            ValueError: a point is not a finite (x, y), lies outside the map or is not free in
                the inflated grid.
            NoPathError: the goal cannot be reached.
        """
        s = self._check_point("start", start)
        t = self._check_point("goal", goal)
        if np.array_equal(s, t):
            return PlannedPath(np.stack([s, t]), 0.0)
        res = self.grid.resolution
        origin = np.asarray(self.grid.origin, dtype=np.float64)
        qs = (s - origin) / res
        qt = (t - origin) / res
        s_cells, s_quad = self._cells_of(qs)
        t_cells, t_quad = self._cells_of(qt)
        pts = np.stack([qs, qt])
        quad = np.array([s_quad, t_quad], dtype=np.int64)
        self._gen += 1
        count = _search(
            self._blk,
            self._kind,
            self._nbmask,
            self._w1,
            pts,
            quad,
            self._links(s_cells),
            self._links(t_cells),
            self._g,
            self._parent,
            self._stamp,
            self._heap,
            self._hpos,
            self._hkey,
            self._gen,
            self._out,
        )
        if count == 0:
            raise NoPathError(
                f"no path from ({s[0]:g}, {s[1]:g}) to ({t[0]:g}, {t[1]:g}) on {self.grid.source}"
                + (f" for radius {self.radius:g} m" if self.radius > 0 else "")
            )
        return self._to_path(self._out[:count][::-1], qs, qt, s, t)

    def _to_path(
        self,
        ids: NDArray[np.int64],
        qs: NDArray[np.float64],
        qt: NDArray[np.float64],
        s: NDArray[np.float64],
        t: NDArray[np.float64],
    ) -> PlannedPath:
        nlat = self._kind.shape[0]
        lat = np.stack([ids % self._w1, ids // self._w1], axis=1).astype(np.float64)
        lat[ids == nlat] = qs
        lat[ids == nlat + 1] = qt
        keep = np.ones(len(lat), dtype=bool)
        keep[1:] = np.any(lat[1:] != lat[:-1], axis=1)  # zero-length links at lattice start/goal
        lat = lat[keep]
        way = np.asarray(self.grid.origin, dtype=np.float64) + lat * self.grid.resolution
        way[0] = s  # exact user input, no round trip through lattice units
        way[-1] = t
        length = float(np.sum(np.hypot(*np.diff(way, axis=0).T)))
        way.setflags(write=False)
        return PlannedPath(way, length)


def plan(
    grid: OccupancyGrid, start: ArrayLike, goal: ArrayLike, radius: float = 0.0
) -> PlannedPath:
    """Theta* path from ``start`` to ``goal`` [m, world frame] for a disc robot of ``radius`` [m].

    Convenience for a single query; keep a :class:`ThetaStar` to plan many on the same map.
    Raises ``ValueError`` for a start/goal outside the map or in an (inflated) obstacle and
    :class:`NoPathError` when the goal is unreachable.
    """
    return ThetaStar(grid, radius).plan(start, goal)
