"""Every compiled kernel against its numpy reference, on random inputs, in both builds.

The pairs (``docs/architecture.md``): :mod:`swarm.control.fields_numba` against
:mod:`swarm.control.static_field` and :mod:`swarm.control.dipole_field`;
:mod:`swarm.control.safety_numba` against :mod:`swarm.control.safety`; the neighbour selection
(:mod:`swarm.control.neighbours_numba`) against a plain numpy filter; the agent's peer handling
(:mod:`swarm.agent.peers_numba`) against numpy and :func:`~swarm.agent.predict.compensate_peers`;
the distance transform
(:mod:`swarm.core.edt_numba`) against ``scipy.ndimage``, bit for bit. Each twin runs twice: as
numba JIT code and from the ahead-of-time native build (:mod:`swarm.core.native`, built here
if missing), which must also agree with the JIT bit for bit (the dipole-flow results depend on
it). The Theta* kernel has no numpy reference: its native build must plan the same paths.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from swarm.control.dipole_field import anticipation, conflict_weights, extended_pair_forces
from swarm.control.params import DipoleFlowParams
from swarm.control.safety import filter_velocity, half_plane_qp, obstacle_constraints
from swarm.control.state import AgentState, Neighbours
from swarm.control.static_field import FlowField, ObstacleField, segment_is_free
from swarm.core import native
from swarm.core.grid import OccupancyGrid

_KERNELS = {
    "swarm.control.fields_numba": (
        "flow_at", "obstacle_repulsion_at", "pair_force_sum", "segment_free",
        "conflict_weights_at", "anticipation_at",
    ),
    "swarm.control.safety_numba": (
        "filter_velocity_kernel", "half_plane_qp_kernel", "obstacle_constraints_kernel",
    ),
    "swarm.control.neighbours_numba": ("select_peers",),
    "swarm.agent.peers_numba": ("near_peers", "peer_state"),
    "swarm.core.edt_numba": ("edt_squared",),
    "swarm.planning.thetastar_numba": ("theta_star_search",),
}  # fmt: skip


@pytest.fixture(scope="session")
def native_build() -> Path:
    """The current native build (built now when missing; a failed build fails the tests)."""
    from swarm.runtime.native_build import build_native

    path = build_native()
    assert path is not None, "the native kernels could not be built (reason on stderr)"
    return path


@pytest.fixture(params=["jit", "native"])
def k(request: pytest.FixtureRequest) -> SimpleNamespace:
    """Every kernel of one build: the numba JIT twins, or the native build's entry points."""
    out = SimpleNamespace()
    for module, names in _KERNELS.items():
        for name in names:
            if request.param == "jit":
                fn = getattr(importlib.import_module(module), name)
            else:
                request.getfixturevalue("native_build")
                fn = native.native_kernel(module, name)
                assert fn is not None, f"{name} is not in the native build"
            setattr(out, name, fn)
    return out


def near_arrays(
    k: SimpleNamespace, me: AgentState, peers: Neighbours, radius: float, *, extrapolate: bool
) -> np.ndarray:
    """:func:`swarm.control.neighbours.near_arrays`' positions, on the kernel of build ``k``."""
    own = np.array([i == me.id for i in peers.ids], dtype=np.bool_)
    px, py = float(me.position[0]), float(me.position[1])
    _idx, pos, _vel, _rad, _ages = k.select_peers(
        peers.positions, peers.velocities, peers.radii, peers.ages, own, px, py, radius, extrapolate
    )
    return pos


def _clutter(seed: int) -> OccupancyGrid:
    """A 12 m x 8 m map at 0.2 m with random blocks (the kernels' obstacle lookups)."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((40, 60), dtype=bool)
    for _ in range(8):
        x, y = rng.integers(0, 55), rng.integers(0, 35)
        occ[y : y + rng.integers(1, 5), x : x + rng.integers(1, 5)] = True
    return OccupancyGrid(occ, resolution=0.2, origin=(-1.0, 0.5))


@pytest.mark.parametrize("seed", range(6))
def test_compiled_flow_and_obstacle_field_equal_numpy(k: SimpleNamespace, seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    wp = rng.uniform([-1, 0.5], [11, 8.5], (int(rng.integers(2, 7)), 2))
    obs = ObstacleField(grid, 1.0, 0.02, min_distance=0.1)
    for clamp in (False, True):
        f = FlowField(wp, 1.5, 1.0, clamp_to_segment=clamp)
        for q in rng.uniform([-2, 0], [12, 9], (40, 2)):
            lo = int(rng.integers(0, f.n_segments))
            hi = lo + int(rng.integers(1, 3))
            fx, fy, seg = k.flow_at(
                f.starts, f.directions, f.lengths, 1.5, 1.0, clamp, q[0], q[1], lo, hi
            )
            ref = f(q, progress=lo, horizon=hi - lo)[0]
            i, _ = f.nearest_segment(q, progress=lo, horizon=hi - lo)
            np.testing.assert_allclose([fx, fy], ref, atol=1e-12)
            assert seg == i[0]
            ox, oy = grid.origin
            fr = k.obstacle_repulsion_at(
                obs.stack, ox, oy, grid.resolution, q[0], q[1], 0.02, 1.0, 0.1
            )
            np.testing.assert_allclose(fr, obs(q)[0], atol=1e-12)


def _conflict_scene(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """An agent (radius 0.3 m) among ``n`` peers: some at rest, and from 10 peers on one of
    each degenerate kind (the branches of the kernels)."""
    me, v = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
    pos = me + rng.uniform(-4, 4, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    radii = rng.uniform(0.2, 0.4, n)
    vel[: n // 3] *= 0.01  # at rest
    if n > 3:
        vel[3] = v  # no relative motion
        pos[4] = me + 2.0 * v  # dead ahead, closing: a miss of ~0
        vel[4] = -v
    if n > 9:
        pos[5] = me + rng.uniform(-0.3, 0.3, 2)  # overlapping
        away = np.array([0.6, 0.8])
        pos[6] = me + (0.3 + radii[6] + 0.05) * away  # a gap of 0.05 m (below `near`) ...
        vel[6] = v + 0.5 * away  # ... opening: the miss is the gap now
        pos[7] = me + 0.4 * v + np.array([0.1, -0.1])  # a crossing due in t* < tau
        vel[7] = -v
        pos[8], vel[8] = me + np.array([0.5, 0.2]), v  # no relative motion, inside R
        # |u| = 2e-5 m/s (|u|^2 between the two thresholds), closing 4e-5 m in t* = 2 s
        pos[9], vel[9] = me + np.array([4e-5, 0.0]), v - np.array([2e-5, 0.0])
    if n > 10:  # the same slow closing 0.3 m apart: its weight is on the ramp
        side = np.array([0.0, 1.0])
        pos[10], vel[10] = me + (0.6 + radii[10]) * side, v - 2e-5 * side
    return me, v, pos, vel, radii


@pytest.mark.parametrize("seed", range(8))
def test_compiled_conflicts_equal_the_numpy_reference(k: SimpleNamespace, seed: int) -> None:
    """``conflict_weights_at`` and ``anticipation_at`` against ``conflict_weights`` and
    ``anticipation``: no peers, peers at rest, a dead-on meeting, an overlap, a crossing due
    sooner than ``tau``, no relative motion, a relative speed between the two thresholds."""
    rng = np.random.default_rng(seed)
    for n in (0, 1, 5, 12):
        me, v, pos, vel, radii = _conflict_scene(rng, n)
        heading = v / max(np.hypot(*v), 1e-9)
        for clearance in (0.0, 0.2, 0.35):
            w = k.conflict_weights_at(*me, *v, 0.3, pos, vel, radii, 3.0, clearance, 0.1)
            ref = conflict_weights(me, v, 0.3, pos, vel, radii, 3.0, clearance, 0.1)
            np.testing.assert_allclose(w, ref, atol=1e-12)
            got = k.anticipation_at(
                *me, *v, 0.3, pos, vel, radii, *heading, 4.0, clearance, 0.5, 0.5
            )
            want = anticipation(me, v, 0.3, pos, vel, radii, heading, 4.0, clearance, 0.5, 0.5)
            np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_pair_sum_equals_the_numpy_pair_terms(k: SimpleNamespace, seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    flags = {
        k: bool(rng.integers(0, 2))
        for k in ("bounded_near_field", "no_attraction", "see_stationary", "pass_on_right")
    }
    n = 9
    vel = rng.uniform(-1, 1, (n, 2))
    vel[:3] *= 0.01  # stationary peers (the passing-side rule)
    near = Neighbours(
        tuple(f"p{i}" for i in range(n)),
        rng.uniform([1, 2], [7, 7], (n, 2)),
        vel,
        rng.uniform(0.2, 0.4, n),
        np.zeros(n),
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
    fast = k.pair_force_sum(
        pk[0], pk[1], mk[0], mk[1], 0.3, near.positions, near.velocities, near.radii,
        near.velocities, p.rho, p.bounded_near_field, p.no_attraction, p.see_stationary,
        p.gap_gain, p.gap_influence, p.pass_on_right, p.pass_gain, heading[0], heading[1],
        obstacles.stack, ox, oy, grid.resolution, p.safety_margin, p.obstacle_margin,
    )  # fmt: skip
    np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_safety_filter_equals_numpy(k: SimpleNamespace, seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    occ = np.ascontiguousarray(grid.occupied)
    for _ in range(20):
        p = rng.uniform([-1, 0.5], [11, 8.5])
        d_ref, n_ref = obstacle_constraints(grid, p, 1.1)
        ox, oy = grid.origin
        d, n = k.obstacle_constraints_kernel(occ, ox, oy, grid.resolution, p[0], p[1], 1.1, 8)
        np.testing.assert_allclose(d, d_ref, atol=1e-12)
        np.testing.assert_allclose(n, n_ref, atol=1e-12)
        kp = int(rng.integers(0, 8))
        pp = p + rng.uniform(-1.5, 1.5, (kp, 2))
        pr = rng.uniform(0.2, 0.4, kp)
        pt = rng.uniform(0.05, 0.2, kp)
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
        fast = k.filter_velocity_kernel(
            v_des[0], v_des[1], p[0], p[1], 0.3, 1.2, pp, pr, pt, d - 0.3, n, 0.05,
            2.5, 0.04, 0.03, 3.0, v0[0], v0[1], window, stopping,
        )  # fmt: skip
        np.testing.assert_allclose(fast, ref, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("extrapolate", [False, True])
def test_neighbour_selection_equals_a_numpy_filter(
    k: SimpleNamespace, seed: int, extrapolate: bool
) -> None:
    rng = np.random.default_rng(seed)
    n = 30
    pos = rng.uniform(-6, 6, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    ages = rng.uniform(-0.5, 2.0, n)
    pos[:3] = np.nan  # dropped
    ids = (*(f"p{i}" for i in range(n - 1)), "me")  # the last one is the agent itself
    peers = Neighbours(ids, pos, vel, rng.uniform(0.2, 0.4, n), ages)
    me = AgentState("me", np.zeros(2), np.zeros(2), 0.3, 1.0, np.ones(2))
    got = near_arrays(k, me, peers, 4.0, extrapolate=extrapolate)
    a = np.maximum(ages, 0.0)[:, None] if extrapolate else 0.0
    moved = pos + vel * a
    keep = np.isfinite(moved).all(axis=1) & (np.hypot(*moved.T) <= 4.0)
    keep[-1] = False
    np.testing.assert_allclose(got, moved[keep])
    own = np.array([i == me.id for i in peers.ids], dtype=np.bool_)
    idx, _pos, v, r, a_out = k.select_peers(
        peers.positions, peers.velocities, peers.radii, peers.ages, own, 0.0, 0.0, 4.0, extrapolate
    )
    assert idx.tolist() == np.flatnonzero(keep).tolist()
    assert np.array_equal(v, vel[keep]) and np.array_equal(r, peers.radii[keep])
    assert np.array_equal(a_out, np.maximum(ages, 0.0)[keep])  # negative ages count as 0


def test_neighbour_selection_takes_non_finite_ages_as_zero(k: SimpleNamespace) -> None:
    pos = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    ages = np.array([np.nan, -np.inf, 0.5])
    own = np.zeros(3, dtype=np.bool_)
    _idx, _pos, _v, _r, a = k.select_peers(
        pos, np.zeros((3, 2)), np.full(3, 0.3), ages, own, 0.0, 0.0, 4.0, True
    )
    assert a.tolist() == [0.0, 0.0, 0.5]


def _near_reference(pos, order, own, x, y, reach):  # type: ignore[no-untyped-def]
    """The rows :meth:`swarm.agent.near.NearView.peers` keeps, in numpy (its former code)."""
    dx, dy = pos[:, 0] - x, pos[:, 1] - y
    close = np.flatnonzero(dx * dx + dy * dy <= reach * reach)
    keep = close[np.argsort(order[close], kind="stable")]
    return keep[keep != own]


@pytest.mark.parametrize("seed", range(8))
def test_compiled_neighbourhood_peers_equal_numpy(k: SimpleNamespace, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(30):
        n = int(rng.integers(0, 40))
        pos = rng.uniform(0, 12, (n, 2))
        vel = rng.uniform(-1, 1, (n, 2))
        radii = rng.uniform(0.2, 0.4, n)
        flags = rng.integers(0, 8, n).astype(np.uint8)
        order = rng.integers(0, max(n // 2, 1), n).astype(np.uint32)  # ties: the sort is stable
        own = int(rng.integers(-1, n)) if n else -1
        x, y, reach = *rng.uniform(0, 12, 2), float(rng.uniform(0.0, 8.0))
        rows, p, v, r, f = k.near_peers(pos, vel, radii, flags, order, own, x, y, reach)
        want = _near_reference(pos, order, own, x, y, reach)
        assert rows.tolist() == want.tolist()
        assert np.array_equal(p, pos[want]) and np.array_equal(v, vel[want])
        assert np.array_equal(r, radii[want]) and np.array_equal(f, flags[want])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("extrapolate", [False, True])
def test_compiled_peer_state_equals_compensate_peers(
    k: SimpleNamespace, seed: int, extrapolate: bool
) -> None:
    from swarm.agent.predict import compensate_peers
    from swarm.wire.messages import FLAG_MOVER, FLAG_PARKED

    rng = np.random.default_rng(seed)
    n = 25
    pos = rng.uniform(0, 10, (n, 2))
    vel = rng.uniform(-1, 1, (n, 2))
    vel[:5] = 0.0  # at rest: parked ones among them do not grow
    radii = rng.uniform(0.2, 0.4, n)
    flags = rng.integers(0, 16, n).astype(np.uint8)
    times = rng.uniform(0.0, 3.0, n)
    t_now = 2.0  # some times are after it: age 0
    ages = np.maximum(t_now - times, 0.0)
    want_p, want_r = compensate_peers(pos, vel, radii, ages, flags, 3.0, 0.4, extrapolate)
    movers = int(((flags & FLAG_MOVER) != 0).sum())
    args = (pos, vel, radii, times, t_now, flags, 3.0, 0.4, extrapolate)
    p, r, a, m = k.peer_state(*args, True, FLAG_PARKED, FLAG_MOVER)
    assert np.array_equal(a, ages) and m == movers
    assert np.array_equal(p, want_p) and np.array_equal(r, want_r)
    p, r, a, m = k.peer_state(*args, False, FLAG_PARKED, FLAG_MOVER)  # ages only
    assert np.array_equal(p, pos) and np.array_equal(r, radii)
    assert np.array_equal(a, ages) and m == movers


@pytest.mark.parametrize("seed", range(8))
def test_compiled_half_plane_qp_equals_numpy(k: SimpleNamespace, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(50):
        m = int(rng.integers(0, 7))
        ang = rng.uniform(0, 2 * np.pi, m)
        n = np.column_stack([np.cos(ang), np.sin(ang)])
        b = rng.uniform(-0.5, 1.0, m)
        hard = rng.random(m) < 0.3
        v = rng.uniform(-1.5, 1.5, 2)
        ref = half_plane_qp(v, n, b, hard)
        fast = k.half_plane_qp_kernel(v[0], v[1], n, b, hard)
        np.testing.assert_allclose(fast, ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(40))
def test_compiled_distance_transform_equals_scipy_bit_for_bit(
    k: SimpleNamespace, seed: int
) -> None:
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 50, 2))
    blocked = rng.random((h, w)) < rng.uniform(0.0, 0.4)
    if seed % 5 == 0:  # one lone blocked cell: distances of every size
        blocked[:] = False
    blocked[int(rng.integers(h)), int(rng.integers(w))] = True
    got = np.sqrt(k.edt_squared(blocked.astype(np.uint8)))
    assert np.array_equal(got, ndimage.distance_transform_edt(~blocked))


def test_distance_transform_of_nothing_blocked_is_infinite(k: SimpleNamespace) -> None:
    assert np.all(np.isinf(k.edt_squared(np.zeros((3, 4), dtype=np.uint8))))


@pytest.mark.parametrize("seed", range(6))
def test_native_build_equals_the_jit_twins_bit_for_bit(native_build: Path, seed: int) -> None:
    """Same inputs, same bits: what keeps a run identical whichever build an agent loads."""
    rng = np.random.default_rng(seed)
    grid = _clutter(seed)
    p = DipoleFlowParams()
    obstacles = ObstacleField(grid, p.obstacle_influence, p.obstacle_gain, min_distance=0.1)
    jit = importlib.import_module("swarm.control.fields_numba").pair_force_sum
    nat = native.native_kernel("swarm.control.fields_numba", "pair_force_sum")
    assert nat is not None
    for _ in range(50):
        n = int(rng.integers(0, 12))
        args = (*rng.uniform(0, 8, 5), rng.uniform(0, 10, (n, 2)), rng.uniform(-1, 1, (n, 2)),
                rng.uniform(0.2, 0.4, n), rng.uniform(-1, 1, (n, 2)), 0.5, True, True, True,
                p.gap_gain, p.gap_influence, True, p.pass_gain, 0.6, 0.8, obstacles.stack,
                *grid.origin, grid.resolution, p.safety_margin, p.obstacle_margin)  # fmt: skip
        assert np.array_equal(jit(*args), nat(*args))


def test_native_planner_plans_the_jit_paths(native_build: Path) -> None:
    from swarm.planning import thetastar

    rng = np.random.default_rng(3)
    grid = _clutter(3)
    jit = importlib.import_module("swarm.planning.thetastar_numba").theta_star_search
    nat = native.native_kernel("swarm.planning.thetastar_numba", "theta_star_search")
    assert nat is not None
    planner = thetastar.ThetaStar(grid, 0.2)
    free = np.argwhere(~planner.inflated.occupied)
    for _ in range(20):
        a, b = free[rng.choice(len(free), 2, replace=False)]
        start, goal = grid.cell_to_world(a[::-1]), grid.cell_to_world(b[::-1])
        paths = []
        for fn in (jit, nat):
            thetastar._SEARCH = fn
            try:
                paths.append(planner.plan(start, goal).waypoints)
            except thetastar.NoPathError:
                paths.append(None)
        thetastar._SEARCH = None
        assert (paths[0] is None and paths[1] is None) or np.array_equal(paths[0], paths[1])


def test_native_entry_points_convert_or_refuse_bad_arrays(native_build: Path) -> None:
    """Compiled code reads any buffer as its declared type; the wrapper must not let it."""
    flow_at = native.native_kernel("swarm.control.fields_numba", "flow_at")
    assert flow_at is not None
    starts = np.array([[0.0, 0.0], [5.0, 1.0]])
    dirs = np.array([[1.0, 0.0], [0.0, 1.0]])
    lengths = np.array([5.0, 5.0])
    want = flow_at(starts, dirs, lengths, 1.5, 1.0, False, 5.2, 0.7, 1, 2)
    strided = np.full((2, 4), 9.0)
    strided[:, ::2] = starts
    for bad in (strided[:, ::2], np.asfortranarray(starts), starts.astype(np.int64),
                starts.astype(np.float32)):  # fmt: skip
        assert flow_at(bad, dirs, lengths, 1.5, 1.0, False, 5.2, 0.7, 1, 2) == want
    with pytest.raises(TypeError, match="2-D"):
        flow_at(lengths, dirs, lengths, 1.5, 1.0, False, 5.2, 0.7, 1, 2)


def test_signatures_parse() -> None:
    got = native.parse_signature("Tuple((i8[::1], f8[:, ::1]))(f8[:, ::1], u1[:, :], b1, i8)")
    assert got == [(np.dtype(np.float64), 2, True), (np.dtype(np.uint8), 2, False), None, None]


@pytest.mark.parametrize("seed", range(4))
def test_compiled_line_of_sight_equals_numpy_and_dense_sampling(
    k: SimpleNamespace, seed: int
) -> None:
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
        fast = k.segment_free(occ, ox, oy, grid.resolution, a[0], a[1], b[0], b[1])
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
