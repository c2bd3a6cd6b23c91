"""``swarm bench faults``: safety and speed against network delay and loss.

For every scenario, controller, delay, loss and compensation setting it runs the scenario in
realtime **as processes** (one world, one OS process per agent, Zenoh on loopback; the same as
``swarm run --mode realtime --net-delay D --net-jitter J --net-loss P [--no-compensation]``) and
records collisions, the minimum surface gap and the makespan. Jitter is ``--jitter-ratio`` times
the delay (0.3: the 100 ms point has 30 ms jitter). Compensation (the agent predicting itself and
its peers by the age of their data, ``docs/runtime.md``) is a no-op without delay, so at delay 0
only the compensated run is made. Writes ``DIR/faults.json``, ``DIR/faults.png`` and prints a
table (markdown with ``--markdown``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path
from typing import Any

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["register", "run"]

SCENARIOS = ("scenarios/circle16.toml", "scenarios/corridor_swap.toml")
DELAYS = (0.0, 50.0, 100.0, 200.0, 400.0)
LOSSES = (0.0, 0.1, 0.3)


def register(subparsers: Any) -> None:
    """Add ``bench faults``."""
    p = subparsers.add_parser(
        "faults",
        help="collisions, min separation and makespan against network delay and loss",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="S.toml",
                   help="scenario files")  # fmt: skip
    p.add_argument("--delays", nargs="+", type=float, default=list(DELAYS), metavar="MS",
                   help="receive delays [ms] of every agent")  # fmt: skip
    p.add_argument("--losses", nargs="+", type=float, default=list(LOSSES), metavar="P",
                   help="loss probabilities in [0, 1]")  # fmt: skip
    p.add_argument("--jitter-ratio", type=float, default=0.3, metavar="R",
                   help="uniform jitter [ms] = R x delay (0.3)")  # fmt: skip
    p.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        help="controllers (default: dipole-flow, and orca when registered)",
    )
    p.add_argument(
        "--compensation",
        choices=["both", "on", "off"],
        default="both",
        help="with and/or without age compensation (both)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the impairment")
    p.add_argument("--out", default="runs/bench-faults", metavar="DIR", help="output folder")
    p.add_argument("--markdown", action="store_true", help="print the table as markdown")
    p.set_defaults(func=main)


def _points(args: argparse.Namespace, controllers: list[str]) -> list[dict[str, Any]]:
    comps = {"both": (True, False), "on": (True,), "off": (False,)}[args.compensation]
    pts = []
    for sc, ctrl, delay, loss, comp in itertools.product(
        args.scenarios, controllers, args.delays, args.losses, comps
    ):
        if delay == 0 and not comp and True in comps:
            continue  # compensation changes nothing without delay
        pts.append(
            {"scenario": sc, "controller": ctrl, "delay_ms": delay,
             "jitter_ms": round(delay * args.jitter_ratio, 3), "loss": loss,
             "compensation": comp}
        )  # fmt: skip
    return pts


def run(point: dict[str, Any], out: Path, seed: int) -> dict[str, Any]:
    """One point of the sweep as processes; returns the point with its outcome."""
    from swarm.runtime.run import run_scenario
    from swarm.scenario.loader import load_scenario
    from swarm.scenario.overrides import apply_overrides

    t0 = time.monotonic()
    scenario = apply_overrides(
        load_scenario(point["scenario"]), controller=point["controller"], mode="realtime",
        delay_ms=point["delay_ms"], jitter_ms=point["jitter_ms"], loss=point["loss"],
    )  # fmt: skip
    rep = run_scenario(
        scenario, out=out, seed=seed, progress=False, compensation=point["compensation"]
    ).report
    col: dict[str, int] = rep.get("collisions") or {}
    return {
        **point,
        "name": rep.get("scenario"),
        "arrived": rep.get("arrived"),
        "total": rep.get("total"),
        "collisions": int(col.get("agent_agent", 0)) + int(col.get("agent_obstacle", 0)),
        "agent_agent": int(col.get("agent_agent", 0)),
        "min_separation": rep.get("min_separation"),
        "makespan": rep.get("makespan"),
        "wall": round(time.monotonic() - t0, 1),
        "run_folder": str(out),
    }


def _table(rows: list[dict[str, Any]], markdown: bool) -> str:
    head = ["scenario", "controller", "delay ms", "jitter ms", "loss", "comp", "arrived",
            "collisions (agent-agent)", "min sep m", "makespan s", "wall s"]  # fmt: skip
    lines = []
    for r in rows:
        sep = r["min_separation"]
        mk = r["makespan"]
        lines.append([
            str(r["name"]), r["controller"], f"{r['delay_ms']:g}", f"{r['jitter_ms']:g}",
            f"{r['loss']:g}", "on" if r["compensation"] else "off",
            f"{r['arrived']}/{r['total']}", f"{r['collisions']} ({r['agent_agent']})",
            "-" if sep is None else f"{sep:.3f}", "-" if mk is None else f"{mk:.1f}",
            f"{r['wall']:.0f}",
        ])  # fmt: skip
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(row) + " |" for row in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(row[i]) for row in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), *(fmt.format(*row) for row in lines)])


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    keys = sorted({(r["name"], r["controller"], r["loss"], r["compensation"]) for r in rows})
    for key in keys:
        sel = sorted((r for r in rows if (r["name"], r["controller"], r["loss"],
                      r["compensation"]) == key), key=lambda r: r["delay_ms"])  # fmt: skip
        label = f"{key[0]} {key[1]} loss {key[2]:g} comp {'on' if key[3] else 'off'}"
        d = [r["delay_ms"] for r in sel]
        style = "-" if key[3] else "--"
        axes[0].plot(d, [r["min_separation"] for r in sel], style, marker="o", label=label)
        axes[1].plot(d, [r["collisions"] for r in sel], style, marker="o", label=label)
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set(xlabel="delay [ms]", ylabel="min surface gap [m]", title="min separation")
    axes[1].set(xlabel="delay [ms]", ylabel="collisions", title="collisions")
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    """Run the sweep, print the table, write JSON and the plot."""
    from swarm.control.registry import available_controllers

    known = available_controllers()
    controllers = args.controllers or [c for c in ("dipole-flow", "orca") if c in known]
    for c in controllers:
        if c not in known:
            raise InputError(f"unknown controller {c!r}", field="--controllers",
                             fix=f"use one of {', '.join(known)}")  # fmt: skip
    for sc in args.scenarios:
        if not Path(sc).is_file():
            raise InputError("no such file", file=sc, field="--scenarios")
    if not all(d >= 0 for d in args.delays) or not all(0 <= p <= 1 for p in args.losses):
        raise InputError("delays must be >= 0 and losses in [0, 1]", field="--delays/--losses")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    from swarm.runtime.progress import Progress

    points = list(_points(args, controllers))
    with Progress(len(points), "bench faults", unit="runs") as bar:
        for k, pt in enumerate(points):
            folder = out / f"run{k:03d}"
            rows.append(run(pt, folder, args.seed))
            r = rows[-1]
            bar.advance(note=f"{r['name']} {r['controller']} delay {r['delay_ms']:g} loss "
                        f"{r['loss']:g} comp {r['compensation']}: {r['arrived']}/{r['total']} "
                        f"arrived, {r['collisions']} collisions, min sep "
                        f"{r['min_separation']}")  # fmt: skip
            (out / "faults.json").write_text(
                json.dumps({"seed": args.seed, "rows": rows}, indent=2)
            )
    _plot(rows, out / "faults.png")
    print(_table(rows, args.markdown))
    print(f"wrote {out / 'faults.json'} and {out / 'faults.png'}")
    return EXIT_OK
