"""The compiled Theta* kernels: line of sight, a binary heap over flat arrays, the search.

The Python side is :mod:`swarm.planning.thetastar` (rules, lattice tables, the result type). A
Python search is far too slow to be an oracle, so these kernels have no numpy reference; they
are checked against the benchmark ground truth and an independent exact path checker
(``tests/pathcheck.py``). They run as numba JIT code (``cache=True``) or, in an agent process,
from the ahead-of-time build of :mod:`swarm.core.native` (``AOT_EXPORTS`` below).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm.planning.thetastar import KIND_DOUBLE

__all__ = ["AOT_EXPORTS", "theta_star_search"]

# Unit moves in the order of the bits of the neighbour mask.
_DX = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
_DY = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)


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
                if kind[node] == KIND_DOUBLE:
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
def theta_star_search(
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
        s_turns = kind[s] != KIND_DOUBLE  # a double corner is never a turning point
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


AOT_EXPORTS = {
    "theta_star_search": "i8(u1[:, ::1], u1[::1], u1[::1], i8, f8[:, ::1], i8[:, ::1], i8[::1], "
    "i8[::1], f8[::1], i8[::1], i8[::1], i8[::1], i8[::1], f8[::1], i8, i8[::1])",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
