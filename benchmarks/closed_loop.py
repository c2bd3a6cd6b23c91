"""A fast closed-loop harness: World physics + controllers + Theta* in one Python loop.

No transport and no processes: every control tick (``1 / rate`` s, the scenario's broadcast
rate) the harness takes one snapshot of the world, computes every running agent's command from
it (each agent sees the others within :data:`NEIGHBOUR_RADIUS`, data age 0), then applies all of
them at once and advances the physics by ``round(1 / (rate * dt))`` steps -- the same two
phases as the lockstep runtime. ``spawn_at`` injects an agent (retried every tick while its
start is occupied), ``fail_at`` parks it for good (a dead robot that stays where it stops), and
an agent whose controller reports arrival is parked at once (as the world process does).

Seeds: seed ``s`` moves every start by a uniform random offset of at most
:data:`START_JITTER` (3 cm) drawn from ``numpy.random.default_rng(s)`` (when the moved
disc would overlap an obstacle or another agent, the exact start is used), and is passed on to
controllers that accept one (ORCA's seeded preferred-velocity nudge). Seed 0 is perturbed too.

Usage (from the repository root)::

    .venv/bin/python benchmarks/closed_loop.py --suite --seeds 10 --controller dipole-flow
    .venv/bin/python benchmarks/closed_loop.py scenarios/circle32.toml --controller orca \
        --param time_horizon=2 --param nudge=0.1

It prints one line per run and a summary per scenario, and writes JSON with ``--json FILE``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from swarm.control.registry import make_controller
from swarm.control.state import AgentState, Controller, Neighbours
from swarm.core.grid import OccupancyGrid  # noqa: E402
from swarm.planning.thetastar import NoPathError, ThetaStar  # noqa: E402
from swarm.scenario.spec import AgentSpec
from world.physics import World  # noqa: E402

__all__ = [
    "NEIGHBOUR_RADIUS",
    "START_JITTER",
    "SUITE",
    "AgentCase",
    "Case",
    "RunResult",
    "case_from_scenario",
    "run_case",
    "run_scenario",
]

NEIGHBOUR_RADIUS = 5.0
"""Peers within this distance [m, centre to centre] are passed to a controller (the runtime's
default neighbour radius)."""
START_JITTER = 0.03
"""Largest seeded start perturbation [m]."""
SUITE = (
    "paper_fig2",
    "headon_corridor",
    "circle8",
    "circle16",
    "circle32",
    "corridor_swap",
    "doorway",
    "crossing",
    "warehouse20",
    "dead_in_corridor",
    "goals_adjacent",
    "late_injection",
)
"""The scenario files (``scenarios/<name>.toml``) of the benchmark suite."""


AgentCase = AgentSpec
"""One agent of a case: the scenario file's own agent type."""


@dataclass(frozen=True)
class Case:
    """A closed-loop case: a map, agents and the clock (``dt`` [s], ``rate`` [Hz], limit [s])."""

    name: str
    grid: OccupancyGrid
    agents: tuple[AgentCase, ...]
    dt: float = 0.01
    rate: float = 20.0
    time_limit: float = 60.0
    params: Mapping[str, Any] = field(default_factory=dict)
    """Controller parameters from the scenario's ``[controller]`` table (used only when the
    scenario names the same controller)."""
    controller: str = "dipole-flow"


@dataclass
class RunResult:
    """The outcome of one run (the fields of the run folder's report that matter here)."""

    scenario: str
    controller: str
    seed: int
    arrived: int
    total: int
    agent_agent: int
    agent_obstacle: int
    min_separation: float
    min_obstacle_gap: float
    makespan: float | None
    sim_time: float
    wall_time: float
    statuses: dict[str, str]
    arrival_times: dict[str, float]

    @property
    def success(self) -> bool:
        """Every agent not made to fail arrived, with no contact of either kind."""
        return self.arrived == self.total and self.agent_agent == 0 and self.agent_obstacle == 0


def case_from_scenario(path: str | Path) -> Case:
    """The case of a scenario TOML file (via :func:`swarm.scenario.loader.load_scenario`)."""
    from swarm.scenario.loader import load_scenario

    sc = load_scenario(path)
    agents = tuple(
        AgentCase(
            a.id,
            (float(a.start[0]), float(a.start[1])),
            (float(a.goal[0]), float(a.goal[1])),
            float(a.radius),
            float(a.max_speed),
            float(a.spawn_at),
            None if a.fail_at is None else float(a.fail_at),
        )
        for a in sc.agents
    )
    return Case(
        name=Path(path).stem,
        grid=sc.load_grid(),
        agents=agents,
        dt=sc.world.dt,
        rate=sc.world.rate,
        time_limit=sc.world.time_limit,
        params=dict(sc.controller.params),
        controller=sc.controller.name,
    )


def _perturbed_starts(case: Case, seed: int, jitter: float) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out: dict[str, np.ndarray] = {}
    for a in case.agents:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        rad = jitter * math.sqrt(rng.uniform())
        out[a.id] = np.array(a.start) + rad * np.array([math.cos(ang), math.sin(ang)])
    return out


def run_case(
    case: Case,
    controller: str,
    *,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    max_accel: float = 3.0,
    record: bool = False,
    jitter: float = START_JITTER,
) -> tuple[RunResult, dict[str, np.ndarray]]:
    """Run ``case`` with every agent driven by ``controller``.

    Args:
        case: the map, agents and clock.
        controller: a registered controller name.
        seed: perturbs the starts (see the module docstring); given to ORCA's nudge.
        params: controller parameters (override the case's when given).
        max_accel: the world's actuator acceleration bound [m/s^2].
        record: also return every agent's trajectory, ``(T, 3)`` rows ``t, x, y``.
        jitter: largest start perturbation [m] (0: the exact starts).

    Returns:
        The result and (when ``record``) the trajectories by agent id.
    """
    grid = case.grid
    world = World(grid, dt=case.dt, max_accel=max_accel)
    steps_per_tick = max(1, round(1.0 / (case.rate * case.dt)))
    period = steps_per_tick * case.dt
    if params is None:
        params = case.params if controller == case.controller else {}
    params = dict(params)
    if controller == "orca":
        params.setdefault("seed", seed)
    starts = _perturbed_starts(case, seed, jitter)
    planners: dict[float, ThetaStar] = {}
    pending = sorted(case.agents, key=lambda a: a.spawn_at)
    specs = {a.id: a for a in case.agents}
    ctrls: dict[str, Controller] = {}
    running: list[str] = []
    status: dict[str, str] = {a.id: "pending" for a in case.agents}
    arrival: dict[str, float] = {}
    traces: dict[str, list[tuple[float, float, float]]] = {a.id: [] for a in case.agents}
    t0 = time.perf_counter()
    t = 0.0
    n_ticks = math.ceil(case.time_limit / period - 1e-9)
    for _tick in range(n_ticks + 1):
        t = world.time
        # spawns due now
        while pending and pending[0].spawn_at <= t + 1e-9:
            a = pending[0]
            start = starts[a.id]
            reason = world.check_spawn(a.id, start, a.radius, a.max_speed)
            if reason is not None:
                start = np.array(a.start)
                reason = world.check_spawn(a.id, start, a.radius, a.max_speed)
            if reason is not None:
                break  # occupied: retry next tick (keeps spawn order)
            pending.pop(0)
            planner = planners.setdefault(a.radius, ThetaStar(grid, a.radius))
            try:
                path = planner.plan(start, a.goal)
            except (NoPathError, ValueError):
                status[a.id] = "no_path"
                continue
            world.add_agent(a.id, start, a.radius, a.max_speed)
            ctrls[a.id] = make_controller(controller, path=path, grid=grid, params=params)
            running.append(a.id)
            status[a.id] = "running"
        # failures due now
        for aid in list(running):
            fa = specs[aid].fail_at
            if fa is not None and t + 1e-9 >= fa:
                world.park(aid)
                running.remove(aid)
                status[aid] = "failed"
        if not running and not pending:
            break
        if _tick == n_ticks:
            break
        st = world.state()
        row = {aid: k for k, aid in enumerate(st.ids)}
        if record:
            for aid, k in row.items():
                traces[aid].append((t, float(st.positions[k, 0]), float(st.positions[k, 1])))
        cmds: dict[str, np.ndarray] = {}
        pos, vel, radii = st.positions, st.velocities, st.radii
        diff = pos[:, None, :] - pos[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        for aid in list(running):
            k = row[aid]
            spec = specs[aid]
            goal = np.asarray(spec.goal, dtype=np.float64)
            me = AgentState(aid, pos[k], vel[k], float(radii[k]), spec.max_speed, goal)
            ctrl = ctrls[aid]
            if ctrl.arrived(me):
                world.park(aid)
                running.remove(aid)
                status[aid] = "arrived"
                arrival[aid] = t
                continue
            keep = dist[k] <= NEIGHBOUR_RADIUS
            keep[k] = False
            idx = np.flatnonzero(keep)
            peers = Neighbours(
                tuple(st.ids[i] for i in idx),
                pos[idx],
                vel[idx],
                radii[idx],
                np.zeros(len(idx)),
            )
            v = np.asarray(ctrl.command(me, peers, t), dtype=np.float64)
            cmds[aid] = v if v.shape == (2,) and np.all(np.isfinite(v)) else np.zeros(2)
        if cmds:
            ids = list(cmds)
            world.set_commands(ids, np.array([cmds[i] for i in ids]))
        world.step(steps_per_tick)
    for aid in running:
        status[aid] = "timeout"
    for a in pending:
        status[a.id] = "timeout"
    expected = [a.id for a in case.agents if a.fail_at is None]
    coll = world.collisions
    result = RunResult(
        scenario=case.name,
        controller=controller,
        seed=seed,
        arrived=sum(status[i] == "arrived" for i in expected),
        total=len(expected),
        agent_agent=coll["agent_agent"],
        agent_obstacle=coll["agent_obstacle"],
        min_separation=world.min_separation,
        min_obstacle_gap=world.min_obstacle_gap,
        makespan=max(arrival.values()) if arrival else None,
        sim_time=t,
        wall_time=time.perf_counter() - t0,
        statuses=status,
        arrival_times=arrival,
    )
    out = {k: np.array(v) for k, v in traces.items()} if record else {}
    return result, out


def run_scenario(
    path: str | Path,
    controller: str,
    *,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
) -> RunResult:
    """Load a scenario file and run it once (see :func:`run_case`)."""
    result, _ = run_case(case_from_scenario(path), controller, seed=seed, params=params)
    return result


def _parse_params(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, _, raw = item.partition("=")
        low = raw.strip().lower()
        value: Any
        value = low == "true" if low in ("true", "false") else float(raw)
        out[key.strip()] = value
    return out


def _fmt(x: float | None, nd: int = 2) -> str:
    if x is None:
        return "-"
    return f"{x:.{nd}f}"


def summarise(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    """One row per (scenario, controller): arrivals, collisions, makespans over the seeds."""
    rows: list[dict[str, Any]] = []
    keys = sorted({(r.scenario, r.controller) for r in results}, key=lambda k: k)
    order = {name: i for i, name in enumerate(SUITE)}
    keys.sort(key=lambda k: (order.get(k[0], 99), k[0], k[1]))
    for sc, ctl in keys:
        rs = [r for r in results if r.scenario == sc and r.controller == ctl]
        spans = [r.makespan for r in rs if r.makespan is not None and r.arrived == r.total]
        rows.append(
            {
                "scenario": sc,
                "controller": ctl,
                "runs": len(rs),
                "arrived": sum(r.arrived for r in rs),
                "total": sum(r.total for r in rs),
                "success": sum(r.success for r in rs),
                "agent_agent": sum(r.agent_agent for r in rs),
                "agent_obstacle": sum(r.agent_obstacle for r in rs),
                "min_separation": min(r.min_separation for r in rs),
                "makespan_mean": float(np.mean(spans)) if spans else None,
                "makespan_max": float(np.max(spans)) if spans else None,
                "complete_runs": len(spans),
                "wall_time": float(sum(r.wall_time for r in rs)),
            }
        )
    return rows


def _print_summary(rows: Sequence[Mapping[str, Any]]) -> None:
    head = (
        f"{'scenario':<18} {'controller':<18} {'ok':>5} {'arrived':>9} {'aa':>4} {'ao':>4} "
        f"{'min_gap':>8} {'span_mean':>9} {'span_max':>9} {'wall':>6}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['scenario']:<18} {r['controller']:<18} {r['success']:>2}/{r['runs']:<2} "
            f"{r['arrived']:>4}/{r['total']:<4} {r['agent_agent']:>4} {r['agent_obstacle']:>4} "
            f"{_fmt(r['min_separation'], 3):>8} {_fmt(r['makespan_mean']):>9} "
            f"{_fmt(r['makespan_max']):>9} {r['wall_time']:>6.1f}"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: run scenarios x seeds with one controller and parameter set."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="*", help="scenario TOML files")
    ap.add_argument("--suite", action="store_true", help="every scenario of SUITE")
    ap.add_argument("--skip", action="append", default=[], help="suite scenario to leave out")
    ap.add_argument("--controller", default="dipole-flow")
    ap.add_argument("--param", action="append", default=[], help="KEY=VALUE controller parameter")
    ap.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1")
    ap.add_argument("--seed0", type=int, default=0, help="first seed")
    ap.add_argument("--json", type=Path, help="write every run and the summary here")
    ap.add_argument("--quiet", action="store_true", help="summary only")
    args = ap.parse_args(argv)
    paths = [Path(p) for p in args.scenarios]
    if args.suite:
        paths += [ROOT / "scenarios" / f"{n}.toml" for n in SUITE if n not in args.skip]
    if not paths:
        ap.error("give scenario files or --suite")
    params = _parse_params(args.param)
    results: list[RunResult] = []
    for p in paths:
        case = case_from_scenario(p)
        for seed in range(args.seed0, args.seed0 + args.seeds):
            res, _ = run_case(case, args.controller, seed=seed, params=params or None)
            results.append(res)
            if not args.quiet:
                bad = [i for i, s in res.statuses.items() if s not in ("arrived", "failed")]
                print(
                    f"{res.scenario:<18} seed {seed:<3} {res.arrived}/{res.total} "
                    f"aa={res.agent_agent} ao={res.agent_obstacle} "
                    f"gap={res.min_separation:.3f} obs={res.min_obstacle_gap:.3f} "
                    f"span={_fmt(res.makespan)} wall={res.wall_time:.1f}s"
                    + (f" not arrived: {','.join(bad)}" if bad else ""),
                    flush=True,
                )
    rows = summarise(results)
    _print_summary(rows)
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "controller": args.controller,
                    "params": params,
                    "runs": [asdict(r) for r in results],
                    "summary": rows,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
