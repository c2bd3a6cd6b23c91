"""The safety filter against oracles that share no code with it (``tests/test_kernels.py`` only
checks the numba twin against the numpy reference, so a wrong reference would pass there):

* the 2-D QP ``half_plane_qp``: the result satisfies every constraint, is optimal by the KKT
  conditions (``v_des - v`` is a non-negative combination of the normals of the active
  constraints, solved by non-negative least squares), and no feasible point of a dense sample
  around ``v_des`` is closer;
* the closing-speed bound ``b(s)``: its closed form ``w T + w^2 / (2 a) = s``, and a simulated
  stop (hold ``w`` for ``T``, then brake at ``a``, integrated in small steps) covering ``s``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from swarm.control.safety import closing_speed_bound, half_plane_qp


def _feasible_problem(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(v_des, normals, bounds)`` with 1..6 half-planes, all holding at some point ``p``."""
    k = int(rng.integers(1, 7))
    ang = rng.uniform(0, 2 * np.pi, k)
    n = np.column_stack([np.cos(ang), np.sin(ang)])
    p = rng.uniform(-0.5, 0.5, 2)  # a point inside every half-plane (slack >= 0)
    b = n @ p + rng.uniform(0.0, 1.0, k)
    v_des = rng.uniform(-2.0, 2.0, 2)
    return v_des, n, b


CASES = 400


@pytest.mark.parametrize("seed", range(4))
def test_the_qp_result_is_feasible_and_the_nearest_feasible_point(seed: int) -> None:
    rng = np.random.default_rng(seed)
    checked_active = 0
    for _ in range(CASES // 4):
        v_des, n, b = _feasible_problem(rng)
        v = half_plane_qp(v_des, n, b)
        slack = b - n @ v
        assert np.all(slack >= -1e-9), (v_des, n, b, v)  # feasible
        active = slack <= 1e-7
        if not active.any():  # unconstrained optimum: the command itself
            assert np.allclose(v, v_des), (v_des, n, b, v)
            continue
        checked_active += 1
        # KKT: v_des - v = sum lambda_i n_i over the active constraints, lambda >= 0.
        _lam, resid = nnls(n[active].T, v_des - v)
        assert resid < 1e-6, ("not optimal (KKT)", v_des, n, b, v, resid)
        # Brute force: no feasible sample around v_des is closer than v.
        pts = v_des + rng.uniform(-4.0, 4.0, (4000, 2))
        ok = np.all(pts @ n.T <= b, axis=1)
        best = np.min(np.linalg.norm(pts[ok] - v_des, axis=1), initial=np.inf)
        assert np.linalg.norm(v - v_des) <= best + 1e-9, (v_des, n, b, v, best)
    assert checked_active > CASES // 8  # most cases really constrain the command


def test_the_qp_with_two_active_constraints_returns_their_vertex() -> None:
    """A corner by hand: v.x <= 1 and v.y <= 1 with the command (3, 2): the vertex (1, 1)."""
    v = half_plane_qp([3.0, 2.0], [[1.0, 0.0], [0.0, 1.0]], [1.0, 1.0])
    assert v == pytest.approx([1.0, 1.0])


@pytest.mark.parametrize("accel", [0.5, 2.0, 6.0])
@pytest.mark.parametrize("period", [0.0, 0.05, 0.3])
def test_the_closing_speed_bound_is_the_braking_closed_form(accel: float, period: float) -> None:
    s = np.array([0.0, 1e-4, 0.01, 0.1, 0.5, 1.0, 3.0, 10.0])
    w = closing_speed_bound(s, accel, period)
    assert np.all(w >= 0) and np.all(np.diff(w) > 0)  # grows with the share
    assert w * period + w**2 / (2 * accel) == pytest.approx(s, abs=1e-12, rel=1e-9)
    assert closing_speed_bound(-s, accel, period) == pytest.approx(-w)  # back off inside
    # Simulated: hold w for T, then brake at a until stopped; the distance covered is s.
    for wi, si in zip(w, s, strict=True):
        dt = 1e-5
        x, v, t = 0.0, float(wi), 0.0
        while t < period:
            x += v * dt
            t += dt
        while v > 0:
            step = min(v, accel * dt)
            x += (v - step / 2) * dt
            v -= step
        assert x == pytest.approx(si, abs=2e-4 + 1e-3 * si), (wi, si, x)
