"""Figures of runs: ``trajectories.png`` and the demo's side-by-side figure (the paper's Fig. 2).

The figures' module (matplotlib; the fault bench draws its own curve). It draws on
``matplotlib.figure.Figure`` objects with the Agg canvas directly (no pyplot, no global backend), so
it needs no display and is safe in any process.

What :func:`plot_run` draws, all to scale in metres (world frame, y up):

* the map: free cells white, blocked cells black;
* per agent (one colour each): the planned path dashed, the driven trajectory solid, the start
  as an open circle, the goal as a cross, and the agent's disc (its radius, from
  ``record.extra["radii"]``, default 0.3 m) at its last position;
* collisions as red stars, when ``record.extra["collision_points"]`` holds ``[[x, y], ...]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from swarm.core.grid import OccupancyGrid
from swarm.results.record import RunRecord

__all__ = ["agent_colour", "plot_run", "save_run_plot", "save_side_by_side"]

_MAP_CMAP = ListedColormap(["white", "black"])
_DEFAULT_RADIUS = 0.3


def agent_colour(index: int, count: int) -> tuple[float, float, float, float]:
    """RGBA colour of agent ``index`` of ``count``: tab10 up to 10 agents, tab20 up to 20, then
    evenly spread hues."""
    from matplotlib import colormaps

    if count <= 10:
        return tuple(colormaps["tab10"](index % 10))  # type: ignore[return-value]
    if count <= 20:
        return tuple(colormaps["tab20"](index % 20))  # type: ignore[return-value]
    return tuple(colormaps["hsv"](index / count))  # type: ignore[return-value]


def _point_map(extra: Mapping[str, object], key: str) -> dict[str, tuple[float, float]]:
    raw = extra.get(key)
    out: dict[str, tuple[float, float]] = {}
    if isinstance(raw, Mapping):
        for k, v in raw.items():
            arr = np.asarray(v, dtype=np.float64).reshape(-1)
            if arr.shape == (2,) and np.all(np.isfinite(arr)):
                out[str(k)] = (float(arr[0]), float(arr[1]))
    return out


def _radii(extra: Mapping[str, object]) -> dict[str, float]:
    raw = extra.get("radii")
    if not isinstance(raw, Mapping):
        return {}
    return {str(k): float(v) for k, v in raw.items() if isinstance(v, int | float)}


def plot_run(
    ax: Axes, grid: OccupancyGrid | None, record: RunRecord, *, title: str | None = None
) -> None:
    """Draw one run on ``ax``: the map ``grid`` (or none), planned paths, trajectories, starts,
    goals, final discs and collision points (see the module docstring)."""
    if grid is not None:
        ax.imshow(
            grid.occupied.astype(np.uint8),
            cmap=_MAP_CMAP,
            vmin=0,
            vmax=1,
            origin="lower",
            extent=grid.extent,
            interpolation="nearest",
        )
    traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
    starts = _point_map(record.extra, "starts")
    goals = _point_map(record.extra, "goals")
    radii = _radii(record.extra)

    ids = list(record.agent_ids)
    for a in record.agents:
        if a.id not in ids:
            ids.append(a.id)
    for agent_id in record.planned_paths:
        if agent_id not in ids:
            ids.append(agent_id)
    index_of = {agent_id: i for i, agent_id in enumerate(record.agent_ids)}
    n = len(ids)
    small = n > 20
    for k, agent_id in enumerate(ids):
        colour = agent_colour(k, n)
        planned = record.planned_paths.get(agent_id)
        if planned is not None and len(planned) >= 2:
            pp = np.asarray(planned, dtype=np.float64)
            ax.plot(pp[:, 0], pp[:, 1], linestyle="--", linewidth=0.9, color=colour, alpha=0.8)
        rows = traj[traj[:, 1] == index_of[agent_id]] if agent_id in index_of else traj[:0]
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        if len(rows):
            ax.plot(rows[:, 2], rows[:, 3], linestyle="-", linewidth=1.4, color=colour)
        start = starts.get(agent_id)
        if start is None and len(rows):
            start = (float(rows[0, 2]), float(rows[0, 3]))
        if start is None and planned is not None and len(planned):
            start = (float(planned[0][0]), float(planned[0][1]))
        goal = goals.get(agent_id)
        if goal is None and planned is not None and len(planned):
            goal = (float(planned[-1][0]), float(planned[-1][1]))
        if start is not None:
            ax.plot(*start, marker="o", markersize=4 if small else 6, mfc="none", color=colour)
        if goal is not None:
            ax.plot(*goal, marker="x", markersize=4 if small else 7, mew=1.5, color=colour)
        if len(rows):
            r = radii.get(agent_id, _DEFAULT_RADIUS)
            disc = Circle(
                (rows[-1, 2], rows[-1, 3]),
                r,
                facecolor=colour,
                edgecolor="black",
                linewidth=0.5,
                alpha=0.6,
            )
            ax.add_patch(disc)
            if not small:
                ax.annotate(
                    agent_id,
                    (rows[-1, 2], rows[-1, 3]),
                    fontsize=7,
                    xytext=(3, 3),
                    textcoords="offset points",
                )

    points = np.asarray(record.extra.get("collision_points", []), dtype=np.float64).reshape(-1, 2)
    if len(points):
        ax.scatter(
            points[:, 0],
            points[:, 1],
            marker="*",
            s=90,
            color="red",
            edgecolors="black",
            linewidths=0.5,
            zorder=5,
        )
    _legend(ax, contacts=bool(len(points)))
    if grid is not None:
        xmin, xmax, ymin, ymax = grid.extent
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title is None:
        rep_ok = sum(1 for a in record.agents if a.arrived)
        title = f"{record.scenario} · {record.controller} · arrived {rep_ok}/{len(record.agents)}"
    ax.set_title(title, fontsize=9)


def _legend(ax: Axes, *, contacts: bool) -> None:
    """What the marks mean (in grey: every agent has its own colour), outside the map."""
    from matplotlib.lines import Line2D

    grey = "0.3"
    items = [
        Line2D([], [], linestyle="--", linewidth=0.9, color=grey, label="planned path"),
        Line2D([], [], linestyle="-", linewidth=1.4, color=grey, label="driven"),
        Line2D([], [], linestyle="", marker="o", mfc="none", color=grey, label="start"),
        Line2D([], [], linestyle="", marker="x", mew=1.5, color=grey, label="goal"),
        Line2D(
            [],
            [],
            linestyle="",
            marker="o",
            markersize=9,
            alpha=0.6,
            color=grey,
            markeredgecolor="black",
            label="body at the end",
        ),
    ]
    if contacts:
        items.append(Line2D([], [], linestyle="", marker="*", markersize=10, color="red",
                            markeredgecolor="black", label="contact began"))  # fmt: skip
    ax.legend(handles=items, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
              frameon=False, borderaxespad=0.0)  # fmt: skip


def _figure(grid: OccupancyGrid | None, columns: int) -> Figure:
    if grid is not None:
        xmin, xmax, ymin, ymax = grid.extent
        aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    else:
        aspect = 1.0
    width = 7.8 * columns  # the map and its legend beside it
    height = float(np.clip(6.5 * aspect, 2.5, 9.0)) + 0.8
    fig = Figure(figsize=(width, height), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_run_plot(path: str | Path, grid: OccupancyGrid | None, record: RunRecord) -> Path:
    """Write the figure of one run to ``path`` (PNG). Returns the path."""
    fig = _figure(grid, 1)
    plot_run(fig.add_subplot(1, 1, 1), grid, record)
    out = Path(path)
    fig.savefig(out)
    return out


def save_side_by_side(
    path: str | Path,
    grid: OccupancyGrid | None,
    records: Sequence[RunRecord],
    titles: Sequence[str] | None = None,
    **savefig_kwargs: Any,
) -> Path:
    """Write one figure with the runs side by side on the same map (the demo: flow field alone
    vs dipole flow field, the paper's Fig. 2). ``titles`` default to each run's controller."""
    if not records:
        raise ValueError("save_side_by_side needs at least one run")
    if titles is not None and len(titles) != len(records):
        raise ValueError(f"{len(titles)} titles for {len(records)} runs")
    fig = _figure(grid, len(records))
    for k, record in enumerate(records):
        title = titles[k] if titles is not None else None
        plot_run(fig.add_subplot(1, len(records), k + 1), grid, record, title=title)
    out = Path(path)
    fig.savefig(out, **savefig_kwargs)
    return out
