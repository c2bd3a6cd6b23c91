"""Every compiled kernel against its numpy reference, on random inputs.

The pairs (``docs/architecture.md``): :mod:`swarm.control.fields_numba` against
:mod:`swarm.control.static_field` and :mod:`swarm.control.dipole_field`;
:mod:`swarm.control.safety_numba` against :mod:`swarm.control.safety`; the neighbour selection
against a plain numpy filter.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm.control.dipole_field import extended_pair_forces
from swarm.control.fields_numba import (
    flow_at,
    obstacle_repulsion_at,
    pair_force_sum,
    segment_free,
)
from swarm.control.neighbours import near_arrays
from swarm.control.params import DipoleFlowParams
from swarm.control.safety import filter_velocity, half_plane_qp, obstacle_constraints
from swarm.control.safety_numba import (
    filter_velocity_kernel,
    half_plane_qp_kernel,
    obstacle_constraints_kernel,
)
from swarm.control.state import AgentState, Neighbours
from swarm.control.static_field import FlowField, ObstacleField, segment_is_free
from swarm.core.grid import OccupancyGrid


def _clutter(seed: int) -> OccupancyGrid:
    """A 12 m x 8 m map at 0.2 m with random blocks (the kernels' obstacle lookups)."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((40, 60), dtype=bool)
    for _ in range(8):
        x, y = rng.integers(0, 55), rng.integers(0, 35)
        occ[y : y + rng.integers(1, 5), x : x + rng.integers(1, 5)] = True
    return OccupancyGrid(occ, resolution=0.2, origin=(-1.0, 0.5))


@pytest.mark.parametrize("seed", range(6))
def test_compiled_flow_and_obstacle_field_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    wp = rng.uniform([-1, 0.5], [11, 8.5], (int(rng.integers(2, 7)), 2))
    obs = ObstacleField(grid, 1.0, 0.02, min_distance=0.1)
    for clamp in (False, True):
        f = FlowField(wp, 1.5, 1.0, clamp_to_segment=clamp)
        for q in rng.uniform([-2, 0], [12, 9], (40, 2)):
            lo = int(rng.integers(0, f.n_segments))
            hi = lo + int(rng.integers(1, 3))
            fx, fy, k = flow_at(
                f.starts, f.directions, f.lengths, 1.5, 1.0, clamp, q[0], q[1], lo, hi
            )
            ref = f(q, progress=lo, horizon=hi - lo)[0]
            i, _ = f.nearest_segment(q, progress=lo, horizon=hi - lo)
            np.testing.assert_allclose([fx, fy], ref, atol=1e-12)
            assert k == i[0]
            ox, oy = grid.origin
            fr = obstacle_repulsion_at(
                obs.stack, ox, oy, grid.resolution, q[0], q[1], 0.02, 1.0, 0.1
            )
            np.testing.assert_allclose(fr, obs(q)[0], atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_pair_sum_equals_the_numpy_pair_terms(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    flags = {
        k: bool(rng.integers(0, 2))
        for k in ("bounded_near_field", "no_attraction", "see_stationary", "pass_on_right")
    }
    k = 9
    vel = rng.uniform(-1, 1, (k, 2))
    vel[:3] *= 0.01  # stationary peers (the passing-side rule)
    near = Neighbours(
        tuple(f"p{i}" for i in range(k)),
        rng.uniform([1, 2], [7, 7], (k, 2)),
        vel,
        rng.uniform(0.2, 0.4, k),
        np.zeros(k),
    )
    pk, mk = rng.uniform([2, 3], [5, 5]), rng.uniform(-1, 1, 2)
    heading = np.array([np.cos(seed), np.sin(seed)])
    p = DipoleFlowParams(**flags)
    obstacles = ObstacleField(grid, p.obstacle_influence, p.obstacle_gain, min_distance=0.1)
    ref = extended_pair_forces(
        pk, mk, 0.3, near.positions, near.velocities, near.radii, near.velocities, heading,
        obstacles, rho=p.rho, bounded_near_field=p.bounded_near_field,
        no_attraction=p.no_attraction, see_stationary=p.see_stationary, gap_gain=p.gap_gain,
        gap_influence=p.gap_influence, pass_on_right=p.pass_on_right, pass_gain=p.pass_gain,
        safety_margin=p.safety_margin, obstacle_margin=p.obstacle_margin,
    ).sum(axis=0)  # fmt: skip
    ox, oy = grid.origin
    fast = pair_force_sum(
        pk[0], pk[1], mk[0], mk[1], 0.3, near.positions, near.velocities, near.radii,
        near.velocities, p.rho, p.bounded_near_field, p.no_attraction, p.see_stationary,
        p.gap_gain, p.gap_influence, p.pass_on_right, p.pass_gain, heading[0], heading[1],
        obstacles.stack, ox, oy, grid.resolution, p.safety_margin, p.obstacle_margin,
    )  # fmt: skip
    np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_safety_filter_equals_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    occ = np.ascontiguousarray(grid.occupied)
    for _ in range(20):
        p = rng.uniform([-1, 0.5], [11, 8.5])
        d_ref, n_ref = obstacle_constraints(grid, p, 1.1)
        ox, oy = grid.origin
        d, n = obstacle_constraints_kernel(occ, ox, oy, grid.resolution, p[0], p[1], 1.1, 8)
        np.testing.assert_allclose(d, d_ref, atol=1e-12)
        np.testing.assert_allclose(n, n_ref, atol=1e-12)
        k = int(rng.integers(0, 8))
        pp = p + rng.uniform(-1.5, 1.5, (k, 2))
        pr = rng.uniform(0.2, 0.4, k)
        pt = rng.uniform(0.05, 0.2, k)
        v_des = rng.uniform(-1.5, 1.5, 2)
        v0 = rng.uniform(-1, 1, 2)
        window = float(rng.choice([0.0, 0.15]))
        stopping = bool(rng.integers(0, 2))
        ref = filter_velocity(
            v_des, p, 0.3, 1.2, peer_positions=pp, peer_radii=pr, peer_periods=pt,
            obstacle_gaps=d_ref - 0.3, obstacle_normals=n_ref, obstacle_period=0.05,
            accel=2.5, margin=0.04, obstacle_margin=0.03, velocity=v0, window=window or None,
            stopping=stopping,
        )  # fmt: skip
        fast = filter_velocity_kernel(
            v_des[0], v_des[1], p[0], p[1], 0.3, 1.2, pp, pr, pt, d - 0.3, n, 0.05,
            2.5, 0.04, 0.03, 3.0, v0[0], v0[1], window, stopping,
        )  # fmt: skip
        np.testing.assert_allclose(fast, ref, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("extrapolate", [False, True])
def test_neighbour_selection_equals_a_numpy_filter(seed: int, extrapolate: bool) -> None:
    rng = np.random.default_rng(seed)
    k = 30
    pos = rng.uniform(-6, 6, (k, 2))
    vel = rng.uniform(-1, 1, (k, 2))
    ages = rng.uniform(-0.5, 2.0, k)
    pos[:3] = np.nan  # dropped
    ids = (*(f"p{i}" for i in range(k - 1)), "me")  # the last one is the agent itself
    peers = Neighbours(ids, pos, vel, rng.uniform(0.2, 0.4, k), ages)
    me = AgentState("me", np.zeros(2), np.zeros(2), 0.3, 1.0, np.ones(2))
    got, *_ = near_arrays(me, peers, 4.0, extrapolate=extrapolate)
    a = np.maximum(ages, 0.0)[:, None] if extrapolate else 0.0
    moved = pos + vel * a
    keep = np.isfinite(moved).all(axis=1) & (np.hypot(*moved.T) <= 4.0)
    keep[-1] = False
    np.testing.assert_allclose(got, moved[keep])


@pytest.mark.parametrize("seed", range(8))
def test_compiled_half_plane_qp_equals_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(50):
        k = int(rng.integers(0, 7))
        ang = rng.uniform(0, 2 * np.pi, k)
        n = np.column_stack([np.cos(ang), np.sin(ang)])
        b = rng.uniform(-0.5, 1.0, k)
        hard = rng.random(k) < 0.3
        v = rng.uniform(-1.5, 1.5, 2)
        ref = half_plane_qp(v, n, b, hard)
        fast = half_plane_qp_kernel(v[0], v[1], n, b, hard)
        np.testing.assert_allclose(fast, ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_compiled_line_of_sight_equals_numpy_and_dense_sampling(seed: int) -> None:
    grid = _clutter(seed)
    occ = np.ascontiguousarray(grid.occupied, dtype=np.bool_)
    ox, oy = grid.origin
    rng = np.random.default_rng(seed)
    lo = np.array([ox - 0.3, oy - 0.3])
    hi = np.array([ox + 12.3, oy + 8.3])
    blocked = 0
    for _ in range(150):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if rng.uniform() < 0.2:  # axis-parallel segments, on cell borders too
            b[1] = a[1] = oy + 0.2 * rng.integers(0, 40)
        ref = segment_is_free(grid, a, b)
        fast = segment_free(occ, ox, oy, grid.resolution, a[0], a[1], b[0], b[1])
        assert fast == ref
        # ground truth: points along the segment, any in the open interior of a blocked cell
        pts = a + np.linspace(0.0, 1.0, 4001)[:, None] * (b - a)
        q = (pts - [ox, oy]) / grid.resolution
        inside = np.all((q >= 0) & (q <= [60, 40]), axis=1)
        if not inside.all():
            assert not ref
            continue
        frac = q - np.floor(q)
        interior = np.all((frac > 1e-3) & (frac < 1 - 1e-3), axis=1)
        cells = np.minimum(np.floor(q).astype(int), [59, 39])
        hit = interior & occ[cells[:, 1], cells[:, 0]]
        if hit.any():
            assert not ref
            blocked += 1
    assert blocked > 10
