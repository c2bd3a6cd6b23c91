"""``swarm bench planner``: Theta* speed and path quality against ground truth and a baseline.

For each any-angle benchmark map (AR0500SR, maze512-2-5, random512-20-0, optionally
AcrosstheCape) it takes ``--queries`` evenly spaced queries of the map's scen file (cell corners,
y down: scen point (x, y) is the world point (x, H - y)), plans them with our planner after one
warm-up query, and compares the lengths with the optimal any-angle lengths (Polyanya's for the
Anya-benchmark maps, the scen's own value for AcrosstheCape).

The baseline is python-motion-planning's ``ThetaStar``, run in the same process on the first
``--baseline-queries`` of the same queries. Its grid is cell-centred (a vertex per cell), so it
gets the same start and goal *cells* (the free cell whose top-left corner is the scen point); its
lengths are therefore between cell centres and only roughly comparable (they are reported as a
sanity check). It is slow, hence the smaller query count.

The first-call cost is measured in a fresh interpreter (warm numba cache): importing the planner,
loading the map and planning one query.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.errors import EXIT_OK, InputError

DEFAULT_DATA = "maps/benchmarks/anyangle"
MAPS = {
    "AR0500SR": "anya-benchmark",
    "maze512-2-5": "anya-benchmark",
    "random512-20-0": "anya-benchmark",
    "AcrosstheCape": "gppc-startkit",
}
DEFAULT_MAPS = ("AR0500SR", "maze512-2-5", "random512-20-0")


def register(subparsers: Any) -> None:
    """Add ``bench planner``."""
    p = subparsers.add_parser(
        "planner",
        help="Theta* speed and path length vs ground truth and python-motion-planning",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--data", default=DEFAULT_DATA, help=f"any-angle data folder (default {DEFAULT_DATA})"
    )
    p.add_argument(
        "--maps", nargs="+", default=list(DEFAULT_MAPS), choices=sorted(MAPS), help="maps"
    )
    p.add_argument("--queries", type=int, default=30, metavar="N",
                   help="queries per map for our planner (30)")  # fmt: skip
    p.add_argument(
        "--baseline-queries",
        type=int,
        default=3,
        metavar="N",
        help="queries per map for python-motion-planning, 0 to skip (default 3; it takes seconds "
        "to minutes per query)",
    )
    p.add_argument("--out", default="runs/bench/planner.json", metavar="FILE", help="JSON file")
    p.set_defaults(func=run)


def _scen(path: Path) -> list[tuple[int, int, int, int, float]]:
    rows = []
    for line in path.read_text().splitlines()[1:]:
        if line.strip():
            f = line.split("\t")
            rows.append((int(f[4]), int(f[5]), int(f[6]), int(f[7]), float(f[8])))
    return rows


def _reference(
    base: Path, name: str, queries: list[tuple[int, int, int, int, float]]
) -> list[float]:
    if MAPS[name] != "anya-benchmark":
        return [q[4] for q in queries]
    ref = {}
    for line in (base / f"polyanya_{name}_result.csv").read_text().splitlines()[1:]:
        f = line.split(";")
        ref[int(f[0])] = float(f[7])
    return [ref[i] for i in range(len(queries))]


def _first_call(
    map_file: Path, start: tuple[float, float], goal: tuple[float, float]
) -> dict[str, float]:
    code = (
        "import time\n"
        "t0 = time.perf_counter()\n"
        "from swarm.core.maps import load_map\n"
        "from swarm.planning.thetastar import ThetaStar\n"
        "t1 = time.perf_counter()\n"
        f"grid = load_map({str(map_file)!r}, resolution=1.0)\n"
        "t2 = time.perf_counter()\n"
        f"ThetaStar(grid).plan({start!r}, {goal!r})\n"
        "t3 = time.perf_counter()\n"
        "print(t1 - t0, t2 - t1, t3 - t2, t3 - t0)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=600
    ).stdout.split()
    keys = ("import_s", "load_map_s", "first_plan_s", "total_s")
    return {k: float(v) for k, v in zip(keys, out, strict=True)}


def _baseline(
    occupied: np.ndarray, cells: list[tuple[tuple[int, int], tuple[int, int]]]
) -> tuple[list[float], list[float], str]:
    """python-motion-planning ThetaStar on the given (start cell, goal cell) pairs: times [s],
    lengths [cells], and a note."""
    try:
        from python_motion_planning.common import TYPES, Grid
        from python_motion_planning.path_planner import ThetaStar as BaselineThetaStar
    except ImportError as exc:
        return [], [], f"python-motion-planning not installed ({exc}); `pip install -e '.[bench]'`"
    h, w = occupied.shape
    # its type_map is indexed [x, y] over cell centres; our occupied is [iy, ix]
    type_map = np.where(occupied.T, TYPES.OBSTACLE, TYPES.FREE).astype(np.int8)
    grid = Grid(bounds=[[0, w], [0, h]], resolution=1.0, type_map=type_map)
    # warm-up on a tiny open grid: compiles its numba kernels without a long query
    BaselineThetaStar(map_=Grid(bounds=[[0, 5], [0, 5]]), start=(0, 0), goal=(4, 3)).plan()
    times, lengths = [], []
    for s, g in cells:
        planner = BaselineThetaStar(map_=grid, start=s, goal=g)
        t0 = time.perf_counter()
        _, info = planner.plan()
        times.append(time.perf_counter() - t0)
        lengths.append(float(info["length"]) if info["success"] else math.nan)
    return times, lengths, "cell-centred grid, same start/goal cells"


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the table, write the JSON."""
    from rich.console import Console
    from rich.table import Table

    from swarm.core.maps import load_map
    from swarm.planning.thetastar import ThetaStar

    data = Path(args.data)
    if not data.is_dir():
        raise InputError("no such folder", field="--data", fix="point it at the any-angle data set")
    if args.queries < 1 or args.baseline_queries < 0:
        raise InputError("must be >= 1 (and --baseline-queries >= 0)", field="--queries")
    results: dict[str, Any] = {
        "maps": {},
        "queries": args.queries,
        "baseline_queries": args.baseline_queries,
    }
    from swarm.runtime.progress import Progress

    with Progress(len(args.maps), "bench planner", unit="maps") as bar:
        for name in args.maps:
            base = data / MAPS[name]
            map_file = base / f"{name}.map"
            grid = load_map(map_file, resolution=1.0)
            h = grid.height
            allq = _scen(base / f"{name}.map.scen")
            ref_all = _reference(base, name, allq)
            idx = np.linspace(0, len(allq) - 1, min(args.queries, len(allq))).round().astype(int)
            queries = [allq[i] for i in idx]
            refs = [ref_all[i] for i in idx]
            points = [
                ((float(sx), float(h - sy)), (float(gx), float(h - gy)))
                for sx, sy, gx, gy, _ in queries
            ]
            t0 = time.perf_counter()
            planner = ThetaStar(grid)
            setup = time.perf_counter() - t0
            planner.plan(*points[-1])  # warm-up
            ours, ratios = [], []
            for (s, g), ref in zip(points, refs, strict=True):
                t0 = time.perf_counter()
                path = planner.plan(s, g)
                ours.append(time.perf_counter() - t0)
                ratios.append(path.length / ref)
            entry: dict[str, Any] = {
                "size": [grid.width, grid.height],
                "scen_indices": idx.tolist(),
                "ours_median_ms": 1e3 * statistics.median(ours),
                "ours_mean_ms": 1e3 * statistics.fmean(ours),
                "ours_max_ms": 1e3 * max(ours),
                "ours_setup_ms": 1e3 * setup,
                "length_ratio_mean": statistics.fmean(ratios),
                "length_ratio_max": max(ratios),
                "length_ratio_min": min(ratios),
            }
            if args.baseline_queries > 0:
                nb = min(args.baseline_queries, len(queries))
                # scen corner (x, y) = top-left corner of MovingAI cell (x, y) = our cell (x, H-1-y)
                cells = [((sx, h - 1 - sy), (gx, h - 1 - gy)) for sx, sy, gx, gy, _ in queries[:nb]]
                times, lengths, note = _baseline(grid.occupied, cells)
                entry["baseline_note"] = note
                if times:
                    ours_same = ours[:nb]
                    entry["baseline_median_ms"] = 1e3 * statistics.median(times)
                    entry["ours_median_ms_same_queries"] = 1e3 * statistics.median(ours_same)
                    entry["speedup_same_queries"] = statistics.median(times) / statistics.median(
                        ours_same
                    )
                    entry["baseline_length_ratio"] = [
                        ln / r for ln, r in zip(lengths, refs[:nb], strict=True)
                    ]
                    entry["baseline_failed"] = sum(math.isnan(x) for x in lengths)
            results["maps"][name] = entry
            bar.advance(note=f"{name} done")
    first = args.maps[0]
    fq = _scen(data / MAPS[first] / f"{first}.map.scen")[0]
    hf = load_map(data / MAPS[first] / f"{first}.map").height
    results["first_call"] = {
        "map": first,
        **_first_call(
            data / MAPS[first] / f"{first}.map",
            (float(fq[0]), float(hf - fq[1])),
            (float(fq[2]), float(hf - fq[3])),
        ),
    }

    table = Table(title="swarm bench planner (Theta*)")
    for col in (
        "map",
        "ours median ms",
        "ours max ms",
        "len ratio mean",
        "len ratio max",
        "baseline median ms",
        "ours ms (same q.)",
        "speed-up",
        "baseline len ratio",
    ):
        table.add_column(col, justify="right")
    for name, e in results["maps"].items():
        bl = e.get("baseline_length_ratio")
        table.add_row(
            name,
            f"{e['ours_median_ms']:.2f}",
            f"{e['ours_max_ms']:.1f}",
            f"{e['length_ratio_mean']:.5f}",
            f"{e['length_ratio_max']:.5f}",
            f"{e['baseline_median_ms']:.0f}" if "baseline_median_ms" in e else "-",
            f"{e['ours_median_ms_same_queries']:.2f}"
            if "ours_median_ms_same_queries" in e
            else "-",
            f"{e['speedup_same_queries']:.0f}x" if "speedup_same_queries" in e else "-",
            f"{min(bl):.3f}..{max(bl):.3f}" if bl else "-",
        )
    console = Console(width=None if sys.stdout.isatty() else 160)
    console.print(table)
    fc = results["first_call"]
    console.print(
        f"first call in a fresh process ({fc['map']}): import {fc['import_s'] * 1e3:.0f} ms, "
        f"load map {fc['load_map_s'] * 1e3:.0f} ms, first plan {fc['first_plan_s'] * 1e3:.0f} ms, "
        f"total {fc['total_s'] * 1e3:.0f} ms"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    console.print(f"wrote {out}")
    return EXIT_OK
