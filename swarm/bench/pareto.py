"""``swarm bench pareto``: makespan against the smallest gap, what each second costs.

For every scenario (default circle16 and circle32) it runs, through ``swarm bench scenarios``'s
runner (:func:`swarm.bench.scenarios.run_bench`, the same seeded starts), a sweep of each
controller's safety setting:

* ``dipole-flow``: ``safety_margin`` [m] (the gap the filter keeps to other robots);
* ``orca-accel`` (the fair ORCA in the World): ``tracking_error`` [m] (NH-ORCA's disc growth);
* ``orca-ideal`` (RVO2 in its own simulator): ``radius_margin`` [m] (added to every radius).

One point per setting: the mean makespan of the runs in which every agent arrived against the
smallest surface gap over all seeds (negative = overlap); a point is hollow when some run had a
contact or an agent that did not arrive. Writes ``DIR/pareto.json`` and ``DIR/pareto.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["SWEEPS", "register", "run_pareto"]

SCENARIOS = ("scenarios/circle16.toml", "scenarios/circle32.toml")
SWEEPS: dict[str, tuple[str, tuple[float, ...]]] = {
    "dipole-flow": ("safety_margin", (0.0, 0.04, 0.1, 0.2)),
    "orca-accel": ("tracking_error", (0.02, 0.05, 0.1, 0.2)),
    "orca-ideal": ("radius_margin", (0.0, 0.05, 0.1, 0.2)),
}
"""Controller -> (parameter, values) of the sweep."""


def register(subparsers: Any) -> None:
    """Add ``bench pareto``."""
    p = subparsers.add_parser(
        "pareto",
        help="makespan against smallest gap over each controller's safety setting",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="S.toml")
    p.add_argument("--controllers", default=",".join(SWEEPS),
                   help=f"comma-separated, of {', '.join(SWEEPS)}")  # fmt: skip
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per point (default 3)")
    p.add_argument("--jobs", type=int, default=1, help="parallel runs (processes, default 1)")
    p.add_argument("--out", default="runs/bench-pareto", metavar="DIR")
    p.set_defaults(func=main)


def run_pareto(
    files: Sequence[str], controllers: Sequence[str], seeds: int, *, jobs: int = 1,
    out: Path = Path("runs/bench-pareto"), progress: bool = True,
) -> list[dict[str, Any]]:  # fmt: skip
    """One point per scenario x controller x setting (module docstring)."""
    from swarm.bench.scenarios import run_bench

    points: list[dict[str, Any]] = []
    for c in controllers:
        key, values = SWEEPS[c]
        for value in values:
            res = run_bench(files, [c], {c: seeds}, jobs=jobs, out=out, plots=False,
                            progress=progress, params={key: value})  # fmt: skip
            for row in res["summary"]:
                points.append({
                    "scenario": row["scenario"], "controller": c, "param": key, "value": value,
                    "runs": row["runs"], "success": row["success"],
                    "contacts": row["agent_agent"] + row["agent_obstacle"],
                    "arrived": row["arrived"], "total": row["total"],
                    "makespan": row["makespan"], "min_separation": row["min_separation"],
                })  # fmt: skip
    return points


def plot(points: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Makespan against smallest gap, one panel per scenario."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scenarios = list(dict.fromkeys(p["scenario"] for p in points))
    fig = Figure(figsize=(5.5 * len(scenarios), 4.2))
    FigureCanvasAgg(fig)
    for k, sc in enumerate(scenarios):
        ax = fig.add_subplot(1, len(scenarios), k + 1)
        for j, c in enumerate(dict.fromkeys(p["controller"] for p in points)):
            sel = [p for p in points if p["scenario"] == sc and p["controller"] == c
                   and p["makespan"] is not None and p["min_separation"] is not None]  # fmt: skip
            if not sel:
                continue
            xs = [p["min_separation"] for p in sel]
            ys = [p["makespan"] for p in sel]
            ax.plot(xs, ys, "-", color=f"C{j}", alpha=0.5)
            for p, x, y in zip(sel, xs, ys, strict=True):
                clean = p["success"] == p["runs"]
                ax.plot([x], [y], "o", color=f"C{j}", mfc=f"C{j}" if clean else "none")
                ax.annotate(f"{p['value']:g}", (x, y), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")  # fmt: skip
            ax.plot([], [], "o-", color=f"C{j}", label=f"{c} ({sel[0]['param']})")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set(xlabel="smallest surface gap over the seeds [m]", ylabel="makespan [s]", title=sc)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(args: argparse.Namespace) -> int:
    """``swarm bench pareto``."""
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for c in controllers:
        if c not in SWEEPS:
            raise InputError(f"no sweep for {c!r}", field="--controllers", fix=", ".join(SWEEPS))
    if args.seeds < 1 or args.jobs < 1:
        raise InputError("must be >= 1", field="--seeds/--jobs")
    for f in args.scenarios:
        if not Path(f).is_file():
            raise InputError("no such scenario file", file=f, field="--scenarios")
    out = Path(args.out)
    t0 = time.perf_counter()
    points = run_pareto(args.scenarios, controllers, args.seeds, jobs=args.jobs, out=out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"command": "swarm bench pareto " + " ".join(sys.argv[3:]), "seeds": args.seeds,
           "wall_time": time.perf_counter() - t0, "points": points}  # fmt: skip
    (out / "pareto.json").write_text(json.dumps(doc, indent=1))
    plot(points, out / "pareto.png")
    for p in points:
        span = "-" if p["makespan"] is None else f"{p['makespan']:.2f}"
        gap = "-" if p["min_separation"] is None else f"{p['min_separation']:.3f}"
        print(f"{p['scenario']:<10} {p['controller']:<12} {p['param']}={p['value']:<5g} "
              f"ok {p['success']}/{p['runs']} contacts {p['contacts']} "
              f"makespan {span} gap {gap}")  # fmt: skip
    print(f"wrote {out / 'pareto.json'} and {out / 'pareto.png'}")
    return EXIT_OK
