"""The compiled twin of the Euclidean distance transform the grid needs (inflation, clearance).

:func:`edt_squared` is the exact squared distance transform of Felzenszwalb and Huttenlocher
("Distance Transforms of Sampled Functions", Theory of Computing 8, 2012): one pass of the 1-D
lower envelope of parabolas down every column, then one along every row. On a grid the squared
distances are integers, exact in float64, so ``sqrt(edt_squared(blocked))`` equals
``scipy.ndimage.distance_transform_edt(~blocked)`` -- the reference, compared bit for bit in
``tests/test_kernels.py``. It lets a process that plans (an agent) inflate its map without
importing scipy; :class:`swarm.core.grid.OccupancyGrid` uses it through the native build
(:mod:`swarm.core.native`) and scipy otherwise.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["AOT_EXPORTS", "edt_squared"]


@njit(cache=True, nogil=True)
def _envelope(
    f: NDArray[np.float64], d: NDArray[np.float64], v: NDArray[np.int64], z: NDArray[np.float64]
) -> None:
    """``d[q] = min_p (q - p)^2 + f[p]`` over the ``n = len(f)`` samples (``inf`` samples take
    no part; all ``inf`` gives ``inf``). ``v`` (n,) and ``z`` (n + 1,) are work space."""
    n = f.shape[0]
    k = -1
    for q in range(n):
        fq = f[q]
        if fq == np.inf:
            continue
        s = -np.inf
        while k >= 0:
            p = v[k]
            s = ((fq + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        z[k] = -np.inf if k == 0 else s
        z[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            d[q] = np.inf
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        p = v[j]
        d[q] = (q - p) * (q - p) + f[p]


@njit(cache=True, nogil=True)
def edt_squared(blocked: NDArray[np.uint8]) -> NDArray[np.float64]:
    """Squared distance [cells^2] from the centre of every cell of ``blocked`` (H, W), non-zero =
    blocked, to the nearest blocked cell centre: 0 on blocked cells, ``inf`` everywhere when
    nothing is blocked."""
    h, w = blocked.shape
    out = np.empty((h, w))
    n = max(h, w)
    f = np.empty(n)
    d = np.empty(n)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1)
    for x in range(w):  # down every column: 0 at blocked cells, inf elsewhere
        for y in range(h):
            f[y] = 0.0 if blocked[y, x] != 0 else np.inf
        _envelope(f[:h], d[:h], v, z)
        for y in range(h):
            out[y, x] = d[y]
    for y in range(h):  # then along every row
        for x in range(w):
            f[x] = out[y, x]
        _envelope(f[:w], d[:w], v, z)
        for x in range(w):
            out[y, x] = d[x]
    return out


AOT_EXPORTS = {
    "edt_squared": "f8[:, ::1](u1[:, ::1])",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
