"""The figures: written without a display, non-trivial, and the side-by-side demo figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarm.core.grid import OccupancyGrid
from swarm.results.plotting import agent_colour, save_run_plot, save_side_by_side
from swarm.results.record import AgentOutcome, RunRecord


def _grid() -> OccupancyGrid:
    occ = np.zeros((100, 200), dtype=bool)  # 20 m x 10 m at 0.1 m/cell
    occ[30:70, 90:110] = True
    return OccupancyGrid(occ, resolution=0.1)


def _record(controller: str, n: int = 3) -> RunRecord:
    t = np.linspace(0.0, 10.0, 101)
    rows = []
    for i in range(n):
        y = 1.0 + i * 8.0 / max(n - 1, 1)
        x = 1.0 + 1.8 * t
        rows.append(
            np.column_stack(
                [
                    t,
                    np.full_like(t, i),
                    x,
                    np.full_like(t, y),
                    np.full_like(t, 1.8),
                    np.zeros_like(t),
                ]
            )
        )
    ids = [f"a{i + 1}" for i in range(n)]
    return RunRecord(
        scenario="plot-test",
        controller=controller,
        transport="inproc",
        seed=0,
        mode="lockstep",
        agents=[AgentOutcome(i, status="arrived", time_to_goal=10.0) for i in ids],
        trajectories=np.concatenate(rows),
        agent_ids=ids,
        planned_paths={i: np.array([[1.0, 1.0], [19.0, 9.0]]) for i in ids},
        extra={"collision_points": [[10.0, 5.0]], "radii": {"a1": 0.5}, "goals": {"a1": [19, 1]}},
    )


def test_run_plot_is_written_and_not_trivial(tmp_path: Path) -> None:
    path = save_run_plot(tmp_path / "t.png", _grid(), _record("flow"))
    assert path.stat().st_size > 20_000
    with Image.open(path) as img:
        rgb = np.asarray(img.convert("RGB"))
    assert img.width > 400 and img.height > 200
    colours = {tuple(c) for c in rgb.reshape(-1, 3)[::37]}
    assert len(colours) > 10  # map, paths in several colours, text: not a blank canvas
    # the obstacle is drawn black
    assert (rgb.reshape(-1, 3) == 0).all(axis=1).sum() > 1000


def test_plot_without_a_map(tmp_path: Path) -> None:
    path = save_run_plot(tmp_path / "nomap.png", None, _record("flow", n=25))
    assert path.stat().st_size > 10_000


def test_side_by_side(tmp_path: Path) -> None:
    records = [_record("flow"), _record("dipole-flow")]
    single = save_run_plot(tmp_path / "one.png", _grid(), records[0])
    both = save_side_by_side(tmp_path / "fig2.png", _grid(), records, ["flow", "dipole flow"])
    with Image.open(single) as a, Image.open(both) as b:
        assert b.width > 1.8 * a.width and b.height == a.height
    with pytest.raises(ValueError, match="titles"):
        save_side_by_side(tmp_path / "x.png", _grid(), records, ["only one"])


def test_colours_are_distinct() -> None:
    for n in (3, 15, 40):
        colours = {agent_colour(i, n) for i in range(n)}
        assert len(colours) == n
