"""Theta* against published ground truth (data in maps/benchmarks, see its SOURCE.md files).

Any-angle sets (scen coordinates are cell *corners*, y down: scen point (x, y) is our world point
(x, H - y)): the reference is Polyanya's optimal length (joined on the scen index) for the three
Anya-benchmark maps and the scen's own 9th field for AcrosstheCape. Mean ratio <= 1.01, max
<= 1.06, never shorter than the optimum (that would be a corner cut), every path valid by the
independent checker of ``pathcheck``.

MovingAI sets: cell centres as start/goal; our length <= the scen's octile optimum.

The default run uses every 4th query of each file; ``-m slow`` runs all of them.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path as FsPath

import numpy as np
import pytest
from pathcheck import path_violations

from swarm.core.maps import load_map
from swarm.planning.thetastar import ThetaStar

MAPS = FsPath(__file__).resolve().parents[1] / "maps" / "benchmarks"
ANYANGLE = [
    ("anya-benchmark", "AR0500SR"),
    ("anya-benchmark", "maze512-2-5"),
    ("anya-benchmark", "random512-20-0"),
    ("gppc-startkit", "AcrosstheCape"),
]
MOVINGAI = sorted((MAPS / "movingai" / "grid2d").glob("*.map.scen")) + sorted(
    (MAPS / "movingai" / "mapf").glob("*-random-1.scen")
)
SUBSET = 4  # default run: every 4th query


def _scen(path: FsPath) -> Iterator[tuple[str, int, int, int, int, float, int]]:
    """(map name, start x, start y, goal x, goal y, value, decimals of value) per data line of a
    MovingAI .scen (blank lines skipped)."""
    lines = path.read_text().splitlines()
    assert lines[0].startswith("version")
    for line in lines[1:]:
        if not line.strip():
            continue
        f = line.split("\t")
        decimals = len(f[8].partition(".")[2])
        yield FsPath(f[1]).name, int(f[4]), int(f[5]), int(f[6]), int(f[7]), float(f[8]), decimals


def _polyanya(path: FsPath) -> dict[int, float]:
    out = {}
    for line in path.read_text().splitlines()[1:]:
        f = line.split(";")
        out[int(f[0])] = float(f[7])
    return out


def _anyangle_case(folder: str, name: str, step: int) -> None:
    base = MAPS / "anyangle" / folder
    grid = load_map(base / f"{name}.map", resolution=1.0)
    h = grid.height
    queries = list(_scen(base / f"{name}.map.scen"))
    if folder == "anya-benchmark":
        ref = _polyanya(base / f"polyanya_{name}_result.csv")
    else:
        ref = {i: q[5] for i, q in enumerate(queries)}
    planner = ThetaStar(grid)
    ratios = []
    for i in range(0, len(queries), step):
        _, sx, sy, gx, gy, _, _ = queries[i]
        start, goal = (float(sx), float(h - sy)), (float(gx), float(h - gy))
        path = planner.plan(start, goal)
        assert tuple(path.waypoints[0]) == start and tuple(path.waypoints[-1]) == goal
        assert path.length >= ref[i] - 1e-6, f"{name} query {i}: shorter than the optimum"
        problems = path_violations(grid.occupied, path.waypoints)
        assert problems == [], f"{name} query {i}: {problems}"
        ratios.append(path.length / ref[i])
    r = np.array(ratios)
    print(f"{name}: {len(r)} queries, mean ratio {r.mean():.5f}, max {r.max():.5f}")
    assert r.mean() <= 1.01, f"{name}: mean length ratio {r.mean():.4f}"
    assert r.max() <= 1.06, f"{name}: max length ratio {r.max():.4f}"


def _movingai_case(scen: FsPath, step: int) -> None:
    queries = list(_scen(scen))
    grid = load_map(scen.parent / queries[0][0], resolution=1.0)
    h = grid.height
    planner = ThetaStar(grid)
    for i in range(0, len(queries), step):
        _, sx, sy, gx, gy, octile, decimals = queries[i]
        start, goal = (sx + 0.5, h - sy - 0.5), (gx + 0.5, h - gy - 0.5)
        path = planner.plan(start, goal)
        # the older DAO scen files print the octile value with 0-5 decimals only
        tol = max(1e-6, 0.5 * 10.0**-decimals)
        assert path.length <= octile + tol, (
            f"{scen.name} query {i}: {path.length} > octile {octile}"
        )
        if i % (4 * step) == 0:
            problems = path_violations(grid.occupied, path.waypoints)
            assert problems == [], f"{scen.name} query {i}: {problems}"


@pytest.mark.parametrize(("folder", "name"), ANYANGLE, ids=[n for _, n in ANYANGLE])
def test_anyangle_subset(folder: str, name: str) -> None:
    _anyangle_case(folder, name, SUBSET)


@pytest.mark.slow
@pytest.mark.parametrize(("folder", "name"), ANYANGLE, ids=[n for _, n in ANYANGLE])
def test_anyangle_all(folder: str, name: str) -> None:
    _anyangle_case(folder, name, 1)


@pytest.mark.parametrize("scen", MOVINGAI, ids=[p.name for p in MOVINGAI])
def test_movingai_octile_subset(scen: FsPath) -> None:
    _movingai_case(scen, SUBSET)


@pytest.mark.slow
@pytest.mark.parametrize("scen", MOVINGAI, ids=[p.name for p in MOVINGAI])
def test_movingai_octile_all(scen: FsPath) -> None:
    _movingai_case(scen, 1)
