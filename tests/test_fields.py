"""The fields pinned (swarm.control.static_field, swarm.control.dipole_field): eq. (1), the
obstacle repulsion, eq. (2), eq. (3)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarm.control.dipole_field import combine, dipole_force, dipole_forces
from swarm.control.static_field import FlowField, ObstacleField
from swarm.core.grid import OccupancyGrid

RHO = 2.0
coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
moment = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


def rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def eq2_reference(
    p_k: np.ndarray, m_k: np.ndarray, p_j: np.ndarray, m_j: np.ndarray, rho: float
) -> np.ndarray:
    """Eq. (2) transcribed literally, one pair at a time (d = p_k - p_j, |d|^5 and |d|^2)."""
    total = np.zeros(2)
    for pj, mj in zip(p_j, m_j, strict=True):
        d = np.asarray(p_k, float) - pj
        r = math.hypot(*d)
        if r == 0.0:
            continue
        total += (
            3
            * rho
            / r**5
            * (
                (mj @ d) * m_k
                + (m_k @ d) * mj
                + (mj @ m_k) * d
                - 5 * (mj @ d) * (m_k @ d) / r**2 * d
            )
        )
    return total


# ------------------------------------------------------------------ eq. (2) by hand
# With u the unit vector from j to k and m = |m|:
#   head-on antiparallel, in line: m_j = m u, m_k = -m u:
#       [(-1) + (-1) + (-1) + 5] m^2 d u = 2 m^2 d u   ->  F = +6 rho m^2 / d^4 u   (repel)
#   in-line parallel (a follower): m_j = m_k = m u:
#       [1 + 1 + 1 - 5] m^2 d u = -2 m^2 d u            ->  F = -6 rho m^2 / d^4 u   (attract)
#   side by side, parallel: m.u = 0:  [m^2 d u]          ->  F = +3 rho m^2 / d^4 u   (repel)
#   side by side, antiparallel:        [-m^2 d u]        ->  F = -3 rho m^2 / d^4 u   (attract)


@settings(max_examples=50, deadline=None)
@given(
    d=st.floats(0.2, 10.0),
    m=st.floats(0.1, 3.0),
    theta=st.floats(0.0, 2 * math.pi),
    rho=st.floats(0.1, 5.0),
)
def test_dipole_in_line_and_side_by_side_magnitudes(
    d: float, m: float, theta: float, rho: float
) -> None:
    r = rot(theta)
    u = r @ np.array([1.0, 0.0])  # from j to k
    w = r @ np.array([0.0, 1.0])  # perpendicular to u
    pj = np.zeros((1, 2))
    pk = d * u
    scale = rho * m**2 / d**4
    cases = {
        "head-on antiparallel": (m * u, -m * u, +6.0),
        "in-line parallel": (m * u, m * u, -6.0),
        "side-by-side parallel": (m * w, m * w, +3.0),
        "side-by-side antiparallel": (m * w, -m * w, -3.0),
    }
    for name, (mj, mk, factor) in cases.items():
        f = dipole_force(pk, mk, pj, mj[None, :], rho)
        np.testing.assert_allclose(
            f, factor * scale * u, rtol=1e-9, atol=1e-12 * scale, err_msg=name
        )


def test_head_on_value_at_two_metres() -> None:
    # 6 * 2.0 * 1^2 / 2^4 = 0.75 exactly, pushing k (at +x) further along +x.
    f = dipole_force([2.0, 0.0], [-1.0, 0.0], [[0.0, 0.0]], [[1.0, 0.0]], 2.0)
    np.testing.assert_allclose(f, [0.75, 0.0], rtol=1e-14)


@settings(max_examples=50, deadline=None)
@given(
    pk=arrays(np.float64, 2, elements=coord),
    pj=arrays(np.float64, 2, elements=coord),
    mk=arrays(np.float64, 2, elements=moment),
    mj=arrays(np.float64, 2, elements=moment),
)
def test_dipole_newton_third_law(
    pk: np.ndarray, pj: np.ndarray, mk: np.ndarray, mj: np.ndarray
) -> None:
    # Swapping j and k flips d and leaves every dot product's sign pattern so that the bracket
    # changes sign: F_kj = -F_jk exactly (forces, not torques).
    if np.linalg.norm(pk - pj) < 1e-3:
        return
    f_on_k = dipole_force(pk, mk, pj[None], mj[None], RHO)
    f_on_j = dipole_force(pj, mj, pk[None], mk[None], RHO)
    np.testing.assert_allclose(f_on_k, -f_on_j, rtol=1e-9, atol=1e-9 * np.abs(f_on_k).max())


def test_dipole_forces_sum_to_zero() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 10, (12, 2))
    m = rng.normal(size=(12, 2))
    f = dipole_forces(p, m, RHO)
    assert np.abs(f).max() > 1e-3
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9 * np.abs(f).max())


def test_zero_moment_feels_and_exerts_nothing() -> None:
    pj = np.array([[1.0, 0.5], [-2.0, 1.0]])
    mj = np.array([[1.0, -0.3], [0.2, 0.9]])
    assert np.all(dipole_force([0, 0], [0, 0], pj, mj, RHO) == 0.0)
    assert np.all(dipole_force([0, 0], [1.0, 0.4], pj, np.zeros((2, 2)), RHO) == 0.0)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 2**31 - 1))
def test_vectorised_equals_reference_loop(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-5, 5, (n, 2))
    m = rng.normal(size=(n, 2))
    mask = rng.random((n, n)) < 0.7
    got = dipole_forces(p, m, RHO, mask)
    for k in range(n):
        js = [j for j in range(n) if j != k and mask[k, j]]
        want = eq2_reference(p[k], m[k], p[js], m[js], RHO)
        np.testing.assert_allclose(got[k], want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            dipole_force(p[k], m[k], p[js], m[js], RHO), want, rtol=1e-9, atol=1e-9
        )


def test_coincident_agents_give_no_nan() -> None:
    p = np.array([[1.0, 1.0], [1.0, 1.0], [3.0, 1.0]])
    m = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    for d_min in (None, 0.6):
        f = dipole_forces(p, m, RHO, d_min=d_min)
        assert np.all(np.isfinite(f))
        # the coincident pair contributes nothing: agent 0 feels only agent 2
        np.testing.assert_allclose(f[0], dipole_force(p[0], m[0], p[2:], m[2:], RHO, d_min=d_min))
    assert np.all(dipole_force([0, 0], [1, 0], np.zeros((0, 2)), np.zeros((0, 2)), RHO) == 0)


def test_near_field_bound() -> None:
    pj = np.array([[0.0, 0.0]])
    mj = np.array([[1.0, 0.0]])
    # beyond d_min the bounded form is the literal one
    f_lit = dipole_force([1.0, 0.0], [-1.0, 0.0], pj, mj, RHO)
    np.testing.assert_allclose(
        dipole_force([1.0, 0.0], [-1.0, 0.0], pj, mj, RHO, d_min=0.6), f_lit, rtol=1e-14
    )
    # inside d_min it keeps the value at d_min (6 rho / 0.6^4 = 92.59...), the literal explodes
    f_in = dipole_force([0.1, 0.0], [-1.0, 0.0], pj, mj, RHO, d_min=0.6)
    np.testing.assert_allclose(f_in, [6 * RHO / 0.6**4, 0.0], rtol=1e-12)
    f_lit_in = dipole_force([0.1, 0.0], [-1.0, 0.0], pj, mj, RHO)
    np.testing.assert_allclose(f_lit_in, [6 * RHO / 0.1**4, 0.0], rtol=1e-12)  # 120000
    with pytest.raises(ValueError, match="d_min"):
        dipole_force([0.1, 0.0], [-1.0, 0.0], pj, mj, RHO, d_min=0.0)


def test_mask_excludes_pairs_and_diagonal() -> None:
    p = np.array([[0.0, 0.0], [2.0, 0.0]])
    m = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert np.all(dipole_forces(p, m, RHO, np.zeros((2, 2), bool)) == 0)
    f = dipole_forces(p, m, RHO, np.array([[True, False], [True, True]]))
    assert np.all(f[0] == 0)
    np.testing.assert_allclose(f[1], [0.75, 0.0])


# ------------------------------------------------------------------ eq. (1)
def eq1_reference(waypoints: np.ndarray, k1: float, k2: float, p: np.ndarray) -> np.ndarray:
    """Eq. (1) one point at a time, nearest segment by a loop."""
    best = None
    for a, b in itertools.pairwise(waypoints):
        seg = b - a
        length = np.linalg.norm(seg)
        n = seg / length
        t = min(max((p - a) @ n, 0.0), length)
        d = np.linalg.norm(p - (a + t * n))
        if best is None or d <= best[0] + 1e-9:  # ties (a corner's outer wedge): later segment
            best = (d, a, n)
    assert best is not None
    d, a, n = best
    ap = a - p
    out: np.ndarray = (1 - math.exp(-k1 * d)) * (ap - (ap @ n) * n) + k2 * math.exp(-k1 * d) * n
    return out


def test_on_the_path_equals_k2_n_exactly() -> None:
    ff = FlowField([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]], k1=1.5, k2=0.8)
    on = np.array([[0.0, 0.0], [1.3, 0.0], [3.999, 0.0], [4.0, 1.0], [4.0, 2.5]])
    want = np.array([[0.8, 0.0], [0.8, 0.0], [0.8, 0.0], [0.0, 0.8], [0.0, 0.8]])
    np.testing.assert_allclose(ff(on), want, atol=1e-15)
    # diagonal segment: n = (0.6, 0.8)
    diag = FlowField([[1.0, 1.0], [4.0, 5.0]], k1=1.0, k2=1.0)
    np.testing.assert_allclose(diag([[2.5, 3.0]]), [[0.6, 0.8]], atol=1e-15)


def test_far_from_the_path_points_back_perpendicular() -> None:
    k1, k2 = 1.5, 1.0
    ff = FlowField([[0.0, 0.0], [10.0, 0.0]], k1, k2)
    for y in (0.5, 2.0, 5.0, 20.0):
        f = ff([[5.0, y]])[0]
        w = math.exp(-k1 * y)
        np.testing.assert_allclose(f, [k2 * w, -(1 - w) * y], rtol=1e-12)
    # at 20 m the field is the perpendicular vector back to the path, |F| -> distance
    f = ff([[5.0, -20.0]])[0]
    assert f[1] > 0
    assert abs(np.linalg.norm(f) - 20.0) < 1e-9
    assert abs(f[0]) < 1e-12


def test_nearest_segment_is_by_segment_distance_not_waypoint() -> None:
    # p = (5, 1): nearest waypoint is (4, 3) (2.24 m, on the third segment), but the nearest
    # segment is the first one (1.0 m) -- the field must follow segment 0 (+x, pull down).
    wp = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 3.0], [4.0, 3.0]])
    p = np.array([[5.0, 1.0]])
    nearest_wp = int(np.argmin(np.linalg.norm(wp - p, axis=1)))
    assert nearest_wp == 3
    ff = FlowField(wp, 1.5, 1.0)
    i, d = ff.nearest_segment(p)
    assert i.tolist() == [0]
    np.testing.assert_allclose(d, [1.0])
    f = ff(p)[0]
    w = math.exp(-1.5)
    np.testing.assert_allclose(f, [w, -(1 - w)], rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(k=st.integers(2, 6), seed=st.integers(0, 2**31 - 1))
def test_flow_vectorised_equals_reference_loop(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    wp = np.cumsum(rng.uniform(-3, 3, (k, 2)), axis=0)
    if np.any(np.linalg.norm(np.diff(wp, axis=0), axis=1) < 1e-3):
        return
    pts = rng.uniform(-10, 10, (9, 2))
    ff = FlowField(wp, 1.2, 0.7)
    got = ff(pts)
    for q, g in zip(pts, got, strict=True):
        np.testing.assert_allclose(g, eq1_reference(wp, 1.2, 0.7, q), rtol=1e-9, atol=1e-12)


def test_progress_and_horizon_keep_a_doubling_back_path_from_capturing() -> None:
    wp = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 1.0], [0.0, 1.0]])
    ff = FlowField(wp, 1.5, 1.0)
    p = np.array([[2.0, 0.6]])  # 0.6 m from segment 0, 0.4 m from segment 2 (going back)
    assert ff.nearest_segment(p)[0].tolist() == [2]
    assert ff(p)[0, 0] < 0  # literal: captured by the return leg
    assert ff.nearest_segment(p, progress=0, horizon=2)[0].tolist() == [0]
    assert ff(p, progress=0, horizon=2)[0, 0] > 0
    assert ff.nearest_segment(p, progress=1)[0].tolist() == [2]


def test_one_point_path_and_duplicate_waypoints() -> None:
    ff = FlowField([[3.0, 4.0]], 1.5, 1.0)
    assert ff.n_segments == 1
    np.testing.assert_allclose(ff([[3.0, 4.0]]), [[0.0, 0.0]])
    f = ff([[5.0, 4.0]])[0]
    np.testing.assert_allclose(f, [-(1 - math.exp(-3.0)) * 2.0, 0.0], rtol=1e-12)
    dup = FlowField([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [2.0, 0.0]], 1.5, 1.0)
    assert dup.n_segments == 1
    np.testing.assert_allclose(dup([[1.0, 0.0]]), [[1.0, 0.0]])
    assert np.all(np.isfinite(dup(np.random.default_rng(0).normal(size=(20, 2)))))


def test_beyond_the_goal_literal_pushes_on_clamped_pulls_back() -> None:
    wp = [[0.0, 0.0], [5.0, 0.0]]
    p = np.array([[8.0, 0.0]])  # 3 m past the goal, on the extended line
    lit = FlowField(wp, 1.5, 1.0)(p)[0]
    np.testing.assert_allclose(lit, [math.exp(-4.5), 0.0], rtol=1e-12)  # away from the goal
    clamped = FlowField(wp, 1.5, 1.0, clamp_to_segment=True)(p)[0]
    assert clamped[0] < 0  # back towards the goal
    np.testing.assert_allclose(clamped, [-3 * (1 - math.exp(-4.5)) + math.exp(-4.5), 0.0])


def test_flow_field_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="waypoints"):
        FlowField(np.zeros((0, 2)), 1.0, 1.0)
    with pytest.raises(ValueError, match="k1"):
        FlowField([[0, 0], [1, 0]], 0.0, 1.0)


# ------------------------------------------------------------------ obstacles
def walled_grid() -> OccupancyGrid:
    occ = np.zeros((80, 80), dtype=bool)  # 8 m x 8 m at 0.1 m
    occ[:, 40:] = True  # a wall filling x >= 4 m
    return OccupancyGrid(occ, resolution=0.1)


def test_obstacle_points_away_and_matches_khatib() -> None:
    grid = walled_grid()
    of = ObstacleField(grid, influence=1.0, gain=0.02)
    ys = np.full(5, 4.05)  # on a row of cell centres, far from the top and bottom borders
    xs = np.array([3.95, 3.75, 3.55, 3.35, 3.15])  # 0.05 .. 0.85 m from the wall at x = 4
    f = of(np.column_stack([xs, ys]))
    d = 4.0 - xs
    np.testing.assert_allclose(of.distance(np.column_stack([xs, ys])), d, atol=1e-12)
    de = np.maximum(d, 0.1)
    want = -0.02 * (1 / de - 1 / 1.0) / de**2
    np.testing.assert_allclose(f[:, 0], want, rtol=1e-9)
    np.testing.assert_allclose(f[:, 1], 0.0, atol=1e-12)
    assert np.all(f[:, 0] < 0)  # away from the wall (which is at +x)
    assert np.all(np.diff(np.abs(f[:, 0])) < 0)  # weaker farther away


def test_obstacle_zero_beyond_influence_and_bounded_inside() -> None:
    of = ObstacleField(walled_grid(), influence=1.0, gain=0.02)
    far = np.array([[2.5, 4.0], [2.0, 2.0], [1.5, 6.5]])  # >= 1.5 m from every wall and border
    assert np.all(of(far) == 0.0)
    bound = 0.02 * (1 / 0.1 - 1) / 0.1**2
    inside = np.array([[4.0, 4.0], [4.3, 4.0], [7.9, 7.9], [-1.0, 3.0], [0.0, 0.0]])
    f = of(inside)
    assert np.all(np.isfinite(f))
    assert np.all(np.linalg.norm(f, axis=1) <= bound * (1 + 1e-12))


def test_obstacle_border_repels_inwards() -> None:
    of = ObstacleField(OccupancyGrid(np.zeros((40, 40), bool), 0.1), 1.0, 0.02)
    f = of([[0.3, 2.0], [2.0, 3.7]])
    assert f[0, 0] > 0 and abs(f[0, 1]) < 1e-12  # left border pushes +x
    assert f[1, 1] < 0 and abs(f[1, 0]) < 1e-12  # top border pushes -y


# ------------------------------------------------------------------ eq. (3)
def test_combine_unit_and_safe() -> None:
    out = combine([3.0, 0.0], [0.0, 0.5], 1.0, 2.0)  # (1, 0) + (0, 1)
    np.testing.assert_allclose(out, [math.sqrt(0.5), math.sqrt(0.5)])
    many = combine(
        np.array([[0.0, 0.0], [0.0, 2.0], [1.0, 0.0]]),
        np.array([[0.0, 0.0], [0.0, 0.0], [-0.5, 0.0]]),
        1.0,
        2.0,
    )
    assert np.all(np.isfinite(many))
    np.testing.assert_allclose(many, [[0, 0], [0, 1], [0, 0]], atol=1e-15)
    np.testing.assert_allclose(combine([0.0, 0.0], [0.0, -4.0], 1.0, 1.0), [0.0, -1.0])


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("shape", [(37, 53), (1, 1), (1, 7), (7, 1), (2, 2)])
def test_distance_at_one_point_is_the_vectorised_lookup(shape: tuple[int, int]) -> None:
    # the controller's per-tick scalar lookup: the same value as the vectorised one, inside,
    # on the edge, off the map, in the obstacles and for NaN, on a grid with an origin off zero
    h, w = shape
    rng = np.random.default_rng(3)
    occ = rng.random(shape) < 0.15
    occ[0, 0] = False  # at least one free cell
    grid = OccupancyGrid(occ, resolution=0.25, origin=(-3.0, 1.5))
    of = ObstacleField(grid, influence=1.0, gain=0.02)
    pts = np.c_[rng.uniform(-5.0, 12.0, 400), rng.uniform(-1.0, 13.0, 400)]
    edges = [[-3.0, 1.5], [-3.0 + w * 0.25, 1.5 + h * 0.25], [np.nan, 2.0], [0.0, np.nan]]
    pts = np.vstack([pts, edges])
    want = of.distance(pts)
    got = np.array([of.distance_at(float(x), float(y)) for x, y in pts])
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[-2:]).all()
