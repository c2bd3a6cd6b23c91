"""``swarm bench scenarios``: every scenario x controller x seed through the real runtime.

Each run goes through :func:`swarm.runtime.run.run_scenario`, exactly as ``swarm run`` does:
the real world and agent code, in this process (``--transport inproc``) or one OS process per
agent over Zenoh (``--transport zenoh``).

Seeds. The runtime itself is deterministic in lockstep and nothing in it varies with
``--seed`` without a network impairment, so the bench varies the *scenario*: seed ``s`` moves
every start by a uniform random offset in a disc of :data:`START_JITTER` (3 cm)
(:func:`swarm.scenario.overrides.perturb_starts`), and seeds ORCA's preferred-velocity nudge
(its ``seed`` parameter). Seed 0 is perturbed too.

Metrics per run (``DIR/scenarios.json``): arrivals, both collision kinds, the smallest
surface-to-surface gap, the makespan, the mean time to goal, the mean driven / planned path
length, and deadlocks: agents whose progress along their own planned path (the arc length of
the nearest path point, its running maximum) grew by less than :data:`DEADLOCK_PROGRESS` in some
window of ``--deadlock-time`` seconds before they arrived or the run ended (computed from the
trajectories). One figure per scenario (``DIR/<scenario>.png``): the first seed's trajectories
of every controller side by side. A Zenoh spot check runs one scenario x one seed x
``dipole-flow`` as real processes in lockstep and compares its outcome with the inproc run.

Which ORCA. ``orca`` is RVO2 in every agent under the World's acceleration bound (its
assumption that a velocity is reached within a step does not hold there); ``orca-accel`` is the
fair ORCA in the World (NH-ORCA's tracking-error discs, :mod:`swarm.control.controllers.
orca_accel`); ``orca-ideal`` is RVO2 in its own simulator on the same perturbed scenario
(:mod:`swarm.bench.orca_ideal`: velocities reached at once, no physics, no network; no figure,
no deadlock count). Every makespan is compared with each of them by name (``ratios``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.bench.metrics import DEADLOCK_PROGRESS, deadlocked_agents, run_metrics
from swarm.bench.orca_ideal import IDEAL, ideal_params, run_ideal
from swarm.core.errors import EXIT_OK, InputError
from swarm.results.record import RunRecord
from swarm.scenario.overrides import START_JITTER, perturb_starts, scenario_with
from swarm.scenario.spec import ControllerSpec, Scenario

__all__ = [
    "DEADLOCK_PROGRESS",
    "START_JITTER",
    "combine",
    "deadlocked_agents",
    "perturbed_scenario",
    "register",
    "run_bench",
    "run_metrics",
    "run_one",
]

CONTROLLERS = ("dipole-flow", "orca-accel", "orca-ideal", "orca", "flow", "dipole-flow-paper")
REFERENCES = ("orca-ideal", "orca-accel", "orca")
"""The ORCAs every makespan is compared with (``ratios``), each by name."""
ROOT = Path(__file__).resolve().parent.parent.parent
FloatArray = NDArray[np.float64]


def register(subparsers: Any) -> None:
    """Add ``bench scenarios``."""
    p = subparsers.add_parser(
        "scenarios",
        help="every scenario x controller x seed: arrivals, collisions, makespan, deadlocks",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenarios",
        default="scenarios/*.toml",
        metavar="GLOB",
        help="scenario files (a glob, or several separated by commas; default scenarios/*.toml)",
    )
    p.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated controllers (default {','.join(CONTROLLERS)})",
    )
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    p.add_argument(
        "--seeds-for",
        action="append",
        default=[],
        metavar="CONTROLLER=N",
        help="fewer (or more) seeds for one controller, e.g. flow=3 (repeatable)",
    )
    p.add_argument("--transport", choices=["inproc", "zenoh"], default="inproc",
                   help="inproc: every run in one process; zenoh: as processes")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1, help="parallel runs (processes, default 1)")
    p.add_argument("--out", default="runs/bench-scenarios", metavar="DIR", help="output folder")
    p.add_argument("--deadlock-time", type=float, default=10.0, metavar="S", help="window [s]")
    p.add_argument(
        "--zenoh-check",
        default="paper_fig2",
        metavar="NAME",
        help="scenario (file stem) of the Zenoh spot check, 'none' to skip (default paper_fig2)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="controller parameter for every run, e.g. rho=0.8 or pass_on_right=false "
        "(repeatable; for sweeps and ablations)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the per-scenario figures")
    p.add_argument("--markdown", action="store_true", help="also print the table as markdown")
    p.add_argument(
        "--combine",
        nargs="+",
        default=None,
        metavar="JSON",
        help="run nothing: merge the runs of earlier scenarios.json files into DIR/scenarios.json "
        "and print one table (e.g. controllers run with different --seeds)",
    )
    p.set_defaults(func=main)


# ----------------------------------------------------------------------------- scenario
def perturbed_scenario(
    scenario: Scenario,
    seed: int,
    controller: str,
    params: Mapping[str, float | bool] | None = None,
) -> Scenario:
    """``scenario`` with the seeded starts of :func:`~swarm.scenario.overrides.perturb_starts`
    and ``controller``: the scenario's controller parameters are kept when it names the same
    controller, ``params`` (``--param``) win over them; ORCA gets ``seed``."""
    params_: dict[str, Any] = (
        dict(scenario.controller.params) if scenario.controller.name == controller else {}
    )
    params_.update(params or {})
    if controller.startswith("orca"):
        params_.setdefault("seed", seed)
    return scenario_with(
        perturb_starts(scenario, seed), controller=ControllerSpec(name=controller, params=params_)
    )


# -------------------------------------------------------------------------------- runs
def run_one(
    path: str,
    controller: str,
    seed: int,
    transport: str,
    out: str | None,
    params: Mapping[str, float | bool] | None = None,
) -> tuple[RunRecord, Scenario]:
    """One run of the scenario file ``path`` through :func:`swarm.runtime.run.run_scenario`:
    returns the record and the perturbed scenario it ran (a process run writes its folder at
    ``out``; an in-process one writes nothing)."""
    from swarm.runtime.run import run_scenario
    from swarm.scenario.loader import load_scenario

    sc = perturbed_scenario(load_scenario(path), seed, controller, params)
    folder = Path(out or f"runs/bench-scenarios/zenoh/{Path(path).stem}-{controller}-{seed}")
    result = run_scenario(
        sc, out=folder, seed=seed, transport=transport, progress=False, write=False
    )
    return result.record, sc


_Task = tuple[str, str, int, str, str | None, float, bool, dict[str, float | bool]]


def _job(args: _Task) -> dict[str, Any]:
    path, controller, seed, transport, out, deadlock_time, keep, params = args
    t0 = time.perf_counter()
    if controller == IDEAL:  # RVO2 in its own simulator, not the World: no record, no figure
        from swarm.scenario.loader import load_scenario

        ideal = load_scenario(path)
        mapping = dict(ideal.controller.params) if ideal.controller.name == "orca" else {}
        mapping.update(params)
        result = run_ideal(perturb_starts(ideal, seed), ideal_params(mapping), seed=seed)
        result.update(file=path, bench_wall=time.perf_counter() - t0)
        return result
    record, sc = run_one(path, controller, seed, transport, out, params)
    row = run_metrics(record, deadlock_time)
    row["file"] = path
    row["bench_wall"] = time.perf_counter() - t0
    if keep:
        row["_record"] = record
        if out is not None:
            from swarm.results.folder import write_run_folder

            folder = Path(out).parent.parent / "runs" / f"{Path(path).stem}-{controller}-s{seed}"
            write_run_folder(folder, record, sc.load_grid(), plot=False)
            row["run_folder"] = str(folder)
    return row


def _files(pattern: str) -> list[str]:
    out: list[str] = []
    for part in (p.strip() for p in pattern.split(",") if p.strip()):
        hits = sorted(str(p) for p in Path().glob(part)) if any(c in part for c in "*?[") else []
        if not hits and Path(part).is_file():
            hits = [part]
        if not hits:
            raise InputError(
                f"no scenario file matches {part!r}", field="--scenarios", fix="give a glob"
            )
        out += [h for h in hits if h not in out]
    return out


def run_bench(
    files: Sequence[str],
    controllers: Sequence[str],
    seeds: Mapping[str, int],
    *,
    transport: str = "inproc",
    jobs: int = 1,
    out: Path = Path("runs/bench-scenarios"),
    deadlock_time: float = 10.0,
    plots: bool = True,
    progress: bool = True,
    params: Mapping[str, float | bool] | None = None,
) -> dict[str, Any]:
    """Run every file x controller x seed; returns ``{"runs": [...], "summary": [...]}`` and
    writes the figures (``out/<scenario>.png``, first seed of each controller). ``params``
    override controller parameters in every run (``--param``)."""
    extra = dict(params or {})
    tasks: list[_Task] = [
        (f, c, s, transport, str(out / "zenoh" / f"{Path(f).stem}-{c}-{s}"), deadlock_time,
         plots and s == 0, extra)
        for f in files for c in controllers for s in range(seeds[c])
    ]  # fmt: skip
    rows: list[dict[str, Any]] = []
    from swarm.runtime.progress import Progress

    with Progress(len(tasks), "bench scenarios", unit="runs", enabled=progress) as bar:
        if jobs > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                for row in pool.map(_job, tasks):
                    rows.append(row)
                    bar.advance(note=_progress_note(row))
        else:
            for task in tasks:
                row = _job(task)
                rows.append(row)
                bar.advance(note=_progress_note(row))
    if plots:
        _plots(rows, files, controllers, out)
    for row in rows:
        row.pop("_record", None)
    return {"runs": rows, "summary": summarise(rows, controllers)}


def _progress_note(row: Mapping[str, Any]) -> str:
    span = row["makespan"]
    return (
        f"{Path(row['file']).stem} {row['controller']} seed {row['seed']} "
        f"{row['arrived']}/{row['total']} aa={row['agent_agent']} ao={row['agent_obstacle']} "
        f"span={'-' if span is None else f'{span:.2f}'} dl={row['deadlocks']} "
        f"wall={row['bench_wall']:.1f}s"
    )


def _plots(
    rows: Sequence[Mapping[str, Any]], files: Sequence[str], ctrls: Sequence[str], out: Path
) -> None:
    from swarm.results.plotting import save_side_by_side
    from swarm.scenario.loader import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    for f in files:
        recs = []
        for c in ctrls:
            hit = [r for r in rows if r["file"] == f and r["controller"] == c and "_record" in r]
            if hit:
                recs.append(hit[0]["_record"])
        if recs:
            grid = load_scenario(f).load_grid()
            titles = [
                f"{r.controller}: {sum(a.arrived for a in r.agents)}/{len(r.agents)}, "
                f"{r.collisions_agent_agent + r.collisions_agent_obstacle} contacts"
                for r in recs
            ]
            save_side_by_side(out / f"{Path(f).stem}.png", grid, recs, titles, dpi=80)


def _mean(xs: Sequence[float | None]) -> float | None:
    vals = [float(x) for x in xs if x is not None]
    return float(np.mean(vals)) if vals else None


def summarise(
    rows: Sequence[Mapping[str, Any]], controllers: Sequence[str]
) -> list[dict[str, Any]]:
    """One row per (scenario, controller) over the seeds; ``ratios[ref]`` = this makespan /
    that of the ORCA ``ref`` (:data:`REFERENCES`: ``orca-ideal`` in RVO2's own simulator,
    ``orca-accel`` and ``orca`` in the World) where ``ref`` succeeded in every seed (rows of
    the other controllers); ``ratio`` is the one to plain ``orca`` (kept for old readers)."""
    out: list[dict[str, Any]] = []
    files = list(dict.fromkeys(r["file"] for r in rows))
    for f in files:
        by: dict[str, dict[str, Any]] = {}
        for c in controllers:
            rs = [r for r in rows if r["file"] == f and r["controller"] == c]
            if not rs:
                continue
            complete = [r for r in rs if r["arrived"] == r["total"]]
            seps = [r["min_separation"] for r in rs if r["min_separation"] is not None]
            by[c] = {
                "scenario": Path(f).stem,
                "controller": c,
                "runs": len(rs),
                "success": sum(bool(r["success"]) for r in rs),
                "arrived": sum(r["arrived"] for r in rs),
                "total": sum(r["total"] for r in rs),
                "agent_agent": sum(r["agent_agent"] for r in rs),
                "agent_obstacle": sum(r["agent_obstacle"] for r in rs),
                "agent_mover": sum(r.get("agent_mover", 0) for r in rs),
                "min_separation": min(seps) if seps else None,
                "makespan": _mean([r["makespan"] for r in complete]),
                "makespan_max": max((r["makespan"] for r in complete), default=None),
                "mean_time_to_goal": _mean([r["mean_time_to_goal"] for r in rs]),
                "path_ratio": _mean([r["path_ratio"] for r in rs]),
                "deadlocks": sum(r["deadlocks"] for r in rs),
                "ratio": None,
                "ratios": {},
            }
        for ref in REFERENCES:
            base = by.get(ref)
            if base is None or base["success"] != base["runs"] or not base["makespan"]:
                continue
            for c, row in by.items():
                if c not in REFERENCES and row["makespan"] is not None:
                    row["ratios"][ref] = row["makespan"] / base["makespan"]
        for row in by.values():
            row["ratio"] = row["ratios"].get("orca")
        out += list(by.values())
    return out


# ------------------------------------------------------------------------------- output
def _f(x: float | None, nd: int = 2) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


_HEAD = ["scenario", "controller", "ok runs", "arrived", "agent-agent", "agent-obstacle",
         "min sep m", "makespan s", "mean ttg s", "path ratio", "deadlocks",
         "/ orca-ideal", "/ orca-accel", "/ orca (World)"]  # fmt: skip


def _cells(r: Mapping[str, Any]) -> list[str]:
    return [
        r["scenario"], r["controller"], f"{r['success']}/{r['runs']}",
        f"{r['arrived']}/{r['total']}",
        str(r["agent_agent"]) + (f" +{r['agent_mover']} mover" if r.get("agent_mover") else ""),
        str(r["agent_obstacle"]),
        _f(r["min_separation"], 3), _f(r["makespan"]), _f(r["mean_time_to_goal"]),
        _f(r["path_ratio"], 3), str(r["deadlocks"]),
        *(_f(r.get("ratios", {}).get(ref), 3) for ref in REFERENCES),
    ]  # fmt: skip


def markdown_table(summary: Sequence[Mapping[str, Any]]) -> str:
    """The summary as a markdown table."""
    lines = ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in summary]
    return "\n".join(lines)


def _print_table(summary: Sequence[Mapping[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="swarm bench scenarios")
    for h in _HEAD:
        table.add_column(h, justify="left" if h in ("scenario", "controller") else "right")
    for r in summary:
        table.add_row(*_cells(r))
    Console(width=200).print(table)


def zenoh_check(path: str, out: Path, deadlock_time: float) -> dict[str, Any]:
    """Run ``path`` x seed 0 x ``dipole-flow`` inproc and as processes over Zenoh (lockstep);
    the two outcomes and whether they match (same statuses and contact counts, makespan and
    minimum separation within 1e-6)."""
    rec_i, _ = run_one(path, "dipole-flow", 0, "inproc", None)
    t0 = time.perf_counter()
    rec_z, _ = run_one(path, "dipole-flow", 0, "zenoh", str(out / "zenoh-check"))
    wall = time.perf_counter() - t0
    a, b = run_metrics(rec_i, deadlock_time), run_metrics(rec_z, deadlock_time)
    keys = ("arrived", "total", "agent_agent", "agent_obstacle", "statuses", "deadlocks")

    def close(x: float | None, y: float | None) -> bool:
        return (x is None and y is None) or (x is not None and y is not None and abs(x - y) <= 1e-6)

    same = all(a[k] == b[k] for k in keys) and all(
        close(a[k], b[k]) for k in ("makespan", "min_separation", "mean_time_to_goal")
    )
    pids = sorted({o.pid for o in rec_z.agents if o.pid is not None})
    return {"scenario": Path(path).stem, "seed": 0, "controller": "dipole-flow", "match": same,
            "inproc": a, "zenoh": b, "zenoh_wall": wall, "agent_pids": pids}  # fmt: skip


def _params(items: Sequence[str], controllers: Sequence[str]) -> dict[str, float | bool]:
    """``--param KEY=VALUE`` items as a mapping (``true``/``false`` are booleans, anything else
    a number), checked against every controller's parameters."""
    from swarm.control.registry import params_from_mapping

    out: dict[str, float | bool] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"expected KEY=VALUE, got {item!r}", field="--param")
        text = raw.strip().lower()
        if text in ("true", "false"):
            out[key.strip()] = text == "true"
            continue
        try:
            out[key.strip()] = float(raw)
        except ValueError:
            raise InputError(
                f"not a number or a boolean: {raw!r}", field=f"--param {key}"
            ) from None
    for c in controllers:
        params_from_mapping("orca" if c == IDEAL else c, out)  # fails here, before any run
    return out


def _seeds(args: argparse.Namespace, controllers: Sequence[str]) -> dict[str, int]:
    out = {c: int(args.seeds) for c in controllers}
    for item in args.seeds_for:
        name, _, n = item.partition("=")
        if name not in out or not n.strip().isdigit():
            raise InputError(
                f"bad value {item!r}", field="--seeds-for", fix="CONTROLLER=N, a listed controller"
            )
        out[name] = int(n)
    return out


def _replot(runs: list[dict[str, Any]], ctrls: Sequence[str], out: Path) -> None:
    """The per-scenario figures from the seed-0 run folders; a seed-0 run without a folder is
    run again (inproc, deterministic) and must give the same metrics as the stored one."""
    from swarm.results.folder import load_record

    files = list(dict.fromkeys(r["file"] for r in runs))
    for f in files:
        for c in ctrls:
            hit = [r for r in runs if r["file"] == f and r["controller"] == c and r["seed"] == 0]
            if not hit:
                continue
            row = hit[0]
            folder = row.get("run_folder")
            if folder and Path(folder, "trajectories.csv").is_file():
                row["_record"] = load_record(Path(folder))
                continue
            record, _ = run_one(f, c, 0, "inproc", None)
            again = run_metrics(record, 10.0)
            keys = ("arrived", "agent_agent", "agent_obstacle", "makespan", "min_separation")
            row["rerun_matches"] = all(again[k] == row[k] for k in keys)
            row["_record"] = record
    _plots(runs, files, ctrls, out)
    for row in runs:
        row.pop("_record", None)


def combine(
    paths: Sequence[str | Path], out: Path, markdown: bool, *, plots: bool = False
) -> dict[str, Any]:
    """Merge the runs of several ``scenarios.json`` files into ``out/scenarios.json`` (one
    summary over all of them, Zenoh checks and commands kept) and print the table. A run of a
    later file replaces the same scenario x controller x seed of an earlier one (a re-run). With
    ``plots`` the per-scenario figures are drawn from the seed-0 run folders (a seed-0 run
    without one is re-run inproc and checked to give the same metrics: ``rerun_matches``)."""
    by_key: dict[tuple[str, str, int], dict[str, Any]] = {}
    docs: list[dict[str, Any]] = []
    for path in paths:
        try:
            doc = json.loads(Path(path).read_text())
            for r in doc["runs"]:  # a later file's run replaces the same scenario/controller/seed
                by_key.pop((Path(r["file"]).stem, r["controller"], int(r["seed"])), None)
                by_key[(Path(r["file"]).stem, r["controller"], int(r["seed"]))] = r
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(
                f"not a scenarios.json of this bench: {exc}", file=str(path), field="--combine"
            ) from exc
        docs.append(doc)
    runs = sorted(by_key.values(), key=lambda r: (r["file"], r["controller"], r["seed"]))
    ctrls = sorted(
        {r["controller"] for r in runs},
        key=lambda c: (CONTROLLERS.index(c) if c in CONTROLLERS else len(CONTROLLERS), c),
    )
    summary = summarise(runs, ctrls)
    if plots:
        _replot(runs, ctrls, out)
    merged: dict[str, Any] = {
        "commands": [d.get("command") for d in docs],
        "sources": [str(p) for p in paths],
        "runs": runs,
        "summary": summary,
        "zenoh_check": next((d["zenoh_check"] for d in docs if d.get("zenoh_check")), None),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenarios.json").write_text(json.dumps(merged, indent=1))
    _print_table(summary)
    if markdown:
        print(markdown_table(summary))
    return merged


def main(args: argparse.Namespace) -> int:
    """``swarm bench scenarios``."""
    from swarm.control.registry import available_controllers

    if args.combine:
        combine(args.combine, Path(args.out), args.markdown, plots=not args.no_plots)
        print(f"wrote {Path(args.out) / 'scenarios.json'}")
        return EXIT_OK

    files = _files(args.scenarios)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for c in controllers:
        if c not in (*available_controllers(), IDEAL):
            raise InputError(
                f"unknown controller {c!r}",
                field="--controllers",
                fix=f"use some of {', '.join((*available_controllers(), IDEAL))}",
            )
    if args.seeds < 1 or args.jobs < 1:
        raise InputError("must be >= 1", field="--seeds/--jobs")
    seeds = _seeds(args, controllers)
    params = _params(args.param, controllers)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = run_bench(files, controllers, seeds, transport=args.transport,
                       jobs=min(args.jobs, os.cpu_count() or 1), out=out,
                       deadlock_time=args.deadlock_time, plots=not args.no_plots,
                       params=params)  # fmt: skip
    check: dict[str, Any] | None = None
    hit = [f for f in files if Path(f).stem == args.zenoh_check]
    if args.zenoh_check != "none" and hit:
        check = zenoh_check(hit[0], out, args.deadlock_time)
    doc = {
        "command": "swarm bench scenarios " + " ".join(sys.argv[3:]),
        "transport": args.transport,
        "seeds": seeds,
        "start_jitter": START_JITTER,
        "deadlock_time": args.deadlock_time,
        "wall_time": time.perf_counter() - t0,
        **result,
        "zenoh_check": check,
    }
    (out / "scenarios.json").write_text(json.dumps(doc, indent=1))
    _print_table(result["summary"])
    if check is not None:
        z = check["zenoh"]
        verdict = "same outcome as inproc" if check["match"] else "DIFFERENT from inproc"
        print(
            f"Zenoh spot check ({check['scenario']}, seed 0, dipole-flow, "
            f"{len(check['agent_pids'])} agent processes): {verdict} (arrived "
            f"{z['arrived']}/{z['total']}, contacts {z['agent_agent']}+{z['agent_obstacle']}, "
            f"makespan {_f(z['makespan'])} s)"
        )
    if args.markdown:
        print(markdown_table(result["summary"]))
    print(f"wrote {out / 'scenarios.json'}")
    return EXIT_OK
