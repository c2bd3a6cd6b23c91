"""``swarm bench random``: seeded random crossings in an open and a cluttered field.

The literature's test (gym-collision-avoidance, CrowdNav; the cases are
:func:`swarm.bench.random_cases.random_case`): for every field, number of agents and case, every
controller drives the same start/goal set. World controllers (``dipole-flow``, the fair ORCA
``orca-accel``, plain ``orca``, ...) run through :func:`swarm.runtime.run.run_scenario` in this
process (lockstep, as ``swarm run --transport inproc``); ``orca-ideal`` is RVO2 in its own
simulator (:mod:`swarm.bench.orca_ideal`). Case ``k`` seeds ORCA's nudge with ``k``.

Per field x N x controller over the cases:

* ``success``: share of cases in which every agent arrived without a contact of either kind;
* ``collision_rate``: share of cases with at least one contact (agent-agent or agent-obstacle);
* ``extra_time_mean`` / ``extra_time_max`` [%]: time to goal over the straight-line ideal
  ``|goal - start| / v_max``, minus 1, over every arrived agent of every case (the ideal ignores
  the 3 m/s^2 start-up and the goal braking, so even a lone robot is a few % over it);
* ``path_ratio``: driven length / straight-line distance, mean over the arrived agents (an
  agent has arrived 0.1 m from its goal, so a straight drive is slightly under 1);
* ``makespan`` [s]: mean over the cases every agent finished.

Writes ``--json FILE`` (every case and the summary) and ``--figure`` (extra time against N, one
panel per field, one line per controller: mean solid, max dashed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.orca_ideal import IDEAL
from swarm.bench.random_cases import FIELDS
from swarm.core.errors import EXIT_OK, InputError

__all__ = ["register", "run_case", "summarise"]

CONTROLLERS = ("dipole-flow", "orca-accel", IDEAL)


def register(subparsers: Any) -> None:
    """Add ``bench random``."""
    p = subparsers.add_parser(
        "random",
        help="seeded random crossings (open and cluttered): success, collisions, extra time",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--agents", default="4,8,16,32", help="numbers of agents (default 4,8,16,32)")
    p.add_argument("--cases", type=int, default=100, help="cases per field and N (default 100)")
    p.add_argument("--fields", default=",".join(FIELDS), help="open,cluttered (default both)")
    p.add_argument("--controllers", default=",".join(CONTROLLERS),
                   help=f"comma-separated (default {','.join(CONTROLLERS)})")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1, help="parallel runs (processes, default 1)")
    p.add_argument("--json", default="runs/bench-random/random.json", metavar="FILE")
    p.add_argument("--figure", default=None, metavar="PNG",
                   help="extra time vs N (default: next to --json, random.png)")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="parameter of the World controllers for every run, e.g. pass_gain=1 "
                   "(repeatable; for ablations; checked against each of them)")  # fmt: skip
    p.add_argument("--markdown", action="store_true", help="also print the table as markdown")
    p.set_defaults(func=main)


def run_case(
    task: tuple[str, int, int, str] | tuple[str, int, int, str, dict[str, float | bool]],
) -> dict[str, Any]:
    """One case (``field, n, case, controller[, params]``): the bench's row of it (``params``:
    the World controller's parameters, ``--param``)."""
    field, n, case, controller = task[:4]
    extra_params: dict[str, float | bool] = dict(task[4]) if len(task) > 4 else {}
    from swarm.bench.random_cases import random_case, straight_times

    t0 = time.perf_counter()
    sc = random_case(field, n, case)
    ideal = straight_times(sc)
    straight = {a.id: ideal[a.id] * a.max_speed for a in sc.agents}
    if controller == IDEAL:
        from swarm.bench.orca_ideal import ideal_params, run_ideal

        res = run_ideal(sc, ideal_params(), seed=case)
        times = {k: v for k, v in res["arrival_times"].items() if v is not None}
        lengths = res["path_lengths"]
        aa, ao = int(res["agent_agent"]), int(res["agent_obstacle"])
        min_sep, makespan = res["min_separation"], res["makespan"]
    else:
        from swarm.results.report import report_dict
        from swarm.runtime.run import run_scenario
        from swarm.scenario.overrides import scenario_with
        from swarm.scenario.spec import ControllerSpec

        params: dict[str, float | bool] = (
            {"seed": float(case)} if controller.startswith("orca") else {}
        )
        params.update(extra_params)
        sc = scenario_with(sc, controller=ControllerSpec(controller, params))
        rep = report_dict(run_scenario(sc, seed=case, transport="inproc", write=False).record)
        times = {a["id"]: a["time_to_goal"] for a in rep["agents"] if a["arrived"]}
        lengths = {a["id"]: a["path_length"] for a in rep["agents"]}
        aa, ao = rep["collisions"]["agent_agent"], rep["collisions"]["agent_obstacle"]
        min_sep, makespan = rep["min_separation"], rep["makespan"]
    extra = [100.0 * (times[k] / ideal[k] - 1.0) for k in times]
    ratio = [lengths[k] / straight[k] for k in times]
    return {
        "field": field, "agents": n, "case": case, "controller": controller,
        "arrived": len(times), "total": n, "agent_agent": aa, "agent_obstacle": ao,
        "min_separation": min_sep, "makespan": makespan if len(times) == n else None,
        "extra_time": extra, "path_ratio": ratio,
        "success": len(times) == n and aa == 0 and ao == 0,
        "wall": time.perf_counter() - t0,
    }  # fmt: skip


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per field x N x controller (module docstring)."""
    out: list[dict[str, Any]] = []
    keys = list(dict.fromkeys((r["field"], r["agents"], r["controller"]) for r in rows))
    for field, n, c in keys:
        rs = [r for r in rows if (r["field"], r["agents"], r["controller"]) == (field, n, c)]
        extra = [x for r in rs for x in r["extra_time"]]
        ratio = [x for r in rs for x in r["path_ratio"]]
        spans = [r["makespan"] for r in rs if r["makespan"] is not None]
        seps = [r["min_separation"] for r in rs if r["min_separation"] is not None]
        out.append({
            "field": field, "agents": n, "controller": c, "cases": len(rs),
            "success": sum(r["success"] for r in rs) / len(rs),
            "collision_rate": sum(r["agent_agent"] + r["agent_obstacle"] > 0 for r in rs) / len(rs),
            "arrived": sum(r["arrived"] for r in rs) / sum(r["total"] for r in rs),
            "extra_time_mean": float(np.mean(extra)) if extra else None,
            "extra_time_max": float(np.max(extra)) if extra else None,
            "path_ratio": float(np.mean(ratio)) if ratio else None,
            "makespan": float(np.mean(spans)) if spans else None,
            "min_separation": min(seps) if seps else None,
        })  # fmt: skip
    return out


def _f(x: float | None, nd: int = 1) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


_HEAD = ["field", "N", "controller", "cases", "success %", "collision %", "arrived %",
         "extra time mean %", "extra time max %", "path ratio", "makespan s",
         "min gap m"]  # fmt: skip


def table(summary: Sequence[dict[str, Any]], markdown: bool) -> str:
    """The summary as text (or markdown)."""
    lines = [
        [r["field"], str(r["agents"]), r["controller"], str(r["cases"]),
         _f(100 * r["success"]), _f(100 * r["collision_rate"]), _f(100 * r["arrived"]),
         _f(r["extra_time_mean"]), _f(r["extra_time_max"]), _f(r["path_ratio"], 3),
         _f(r["makespan"], 2), _f(r["min_separation"], 3)]
        for r in summary
    ]  # fmt: skip
    if markdown:
        out = ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
        out += ["| " + " | ".join(row) + " |" for row in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(row[i]) for row in lines)) for i, h in enumerate(_HEAD)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*_HEAD), *(fmt.format(*row) for row in lines)])


def plot(summary: Sequence[dict[str, Any]], path: Path) -> None:
    """Extra time [%] against N, one panel per field, one colour per controller."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fields = list(dict.fromkeys(r["field"] for r in summary))
    fig = Figure(figsize=(5.5 * len(fields), 4))
    FigureCanvasAgg(fig)
    for k, field in enumerate(fields):
        ax = fig.add_subplot(1, len(fields), k + 1)
        for j, c in enumerate(dict.fromkeys(r["controller"] for r in summary)):
            sel = sorted((r for r in summary if r["field"] == field and r["controller"] == c),
                         key=lambda r: r["agents"])  # fmt: skip
            n = [r["agents"] for r in sel]
            mean = [math.nan if r["extra_time_mean"] is None else r["extra_time_mean"] for r in sel]
            top = [math.nan if r["extra_time_max"] is None else r["extra_time_max"] for r in sel]
            colour = f"C{j}"
            ax.plot(n, mean, "-o", color=colour, label=f"{c} mean")
            ax.plot(n, top, "--", color=colour, alpha=0.6, label=f"{c} max")
        ax.set(xlabel="agents", ylabel="extra time to goal over straight line [%]",
               title=f"{field} field")  # fmt: skip
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")  # the means (a few %) and the tails (100s of %)
        ax.set_ylim(bottom=1.0)
        ns = sorted({r["agents"] for r in summary})
        ax.set_xticks(ns, [str(v) for v in ns])
        ax.set_xticks([], minor=True)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def _ints(text: str, what: str) -> list[int]:
    try:
        out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(
            f"not a list of integers: {text!r}", field=what, fix="e.g. 4,8,16"
        ) from None
    if not out or min(out) < 1:
        raise InputError("need integers >= 1", field=what, fix="e.g. 4,8,16")
    return out


def main(args: argparse.Namespace) -> int:
    """``swarm bench random``."""
    from swarm.control.registry import available_controllers

    agents = _ints(args.agents, "--agents")
    fields = [f.strip() for f in args.fields.split(",") if f.strip()]
    for f in fields:
        if f not in FIELDS:
            raise InputError(f"unknown field {f!r}", field="--fields", fix=", ".join(FIELDS))
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    known = (*available_controllers(), IDEAL)
    for c in controllers:
        if c not in known:
            raise InputError(f"unknown controller {c!r}", field="--controllers",
                             fix=f"use some of {', '.join(known)}")  # fmt: skip
    if args.cases < 1 or args.jobs < 1:
        raise InputError("must be >= 1", field="--cases/--jobs")
    from swarm.bench.scenarios import _params

    world = [c for c in controllers if c != IDEAL]
    params = _params(args.param, world)
    tasks = [(f, n, k, c, params if c != IDEAL else {}) for f in fields for n in agents
             for k in range(args.cases) for c in controllers]  # fmt: skip
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []

    from swarm.runtime.progress import Progress

    with Progress(len(tasks), "bench random", unit="runs") as bar:

        def note(row: dict[str, Any]) -> None:
            rows.append(row)
            bar.advance(note=f"{row['field']} N={row['agents']} case {row['case']} "
                        f"{row['controller']} {row['arrived']}/{row['total']} "
                        f"aa={row['agent_agent']} ao={row['agent_obstacle']} "
                        f"wall={row['wall']:.1f}s")  # fmt: skip

        if args.jobs > 1:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                for row in pool.map(run_case, tasks):
                    note(row)
        else:
            for task in tasks:
                note(run_case(task))
    summary = summarise(rows)
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"command": "swarm bench random " + " ".join(sys.argv[3:]),
           "wall_time": time.perf_counter() - t0, "summary": summary, "runs": rows}  # fmt: skip
    out.write_text(json.dumps(doc, indent=1))
    figure = Path(args.figure) if args.figure else out.with_suffix(".png")
    plot(summary, figure)
    print(table(summary, markdown=False))
    if args.markdown:
        print(table(summary, markdown=True))
    print(f"wrote {out} and {figure}")
    return EXIT_OK
